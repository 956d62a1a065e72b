//! Simulated devices and a harness that connects them to a [`Session`] in virtual time,
//! in the spirit of quinn-proto's test `Pair`.
//!
//! The simulated arm executes trajectories (reporting `Connected`, `Ready`, `Accepted`,
//! `Started`, `Done` with its pose, `Stopped` where it stopped, e-stops and resets); the
//! pour is the pouring model's. The simulated scale reports the grams in the glass with
//! uniform noise of ±`noise_g` and, once in `false_zero_one_in` readings, a false zero
//! (RAS §3.3). Every random draw comes from `rng::stream(seed ^ SIM, trial,
//! reading_number)`, so a resumed session sees exactly the readings an uninterrupted one
//! would have seen. Every reply echoes its request's id.
//!
//! The wall-clock runner of `pourlab-hardware` drives the same devices in real time; the
//! [`Harness`] here drives them in virtual time for tests and experiments.

use std::collections::{BTreeMap, VecDeque};

use super::config::SessionConfig;
use super::fault::FaultKind;
use super::file::SessionFile;
use super::machine::{Session, SessionError, State};
use super::protocol::{
    Answer, Command, Event, Motion, Notice, OperatorEvent, Prompt, PromptKind, RefusedBy, RequestId, RobotCommand,
    RobotEvent, ScaleCommand, ScaleEvent, ShellEvent,
};
use super::safety::{Pose, Trajectory};
use crate::pouring::{self, PourTrace};
use crate::rng;

const SIM_STREAM: u64 = 0x5349_4D5F_5343_414C;

/// Weight of the empty glass the simulated scale tares (g).
pub const SIM_GLASS_G: f64 = 152.0;

/// A motion the simulated arm is executing.
#[derive(Debug, Clone)]
struct Running {
    id: RequestId,
    motion: Motion,
    since_s: f64,
    trajectory: Trajectory,
}

/// The simulated robot and scale.
#[derive(Debug, Clone)]
pub struct SimDevices {
    cfg: SessionConfig,
    queue: Vec<(f64, u64, Event)>,
    order: u64,
    pose: Pose,
    estop: bool,
    uploaded: Option<(Motion, Trajectory)>,
    running: Option<Running>,
    in_glass_g: f64,
    readings_taken: BTreeMap<usize, u64>,
    motions: BTreeMap<usize, u32>,
    reading_requests: BTreeMap<usize, u32>,
    last_trial: usize,
    trace: PourTrace,
    in_glass_at_reading_g: BTreeMap<usize, f64>,
}

impl SimDevices {
    /// Devices behaving as `cfg.sim` says, the arm at the task's start pose.
    pub fn new(cfg: &SessionConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            queue: Vec::new(),
            order: 0,
            pose: {
                let s = cfg.schedule.task.start;
                Pose::new(s[0], s[1], s[2])
            },
            estop: false,
            uploaded: None,
            running: None,
            in_glass_g: 0.0,
            readings_taken: BTreeMap::new(),
            motions: BTreeMap::new(),
            reading_requests: BTreeMap::new(),
            last_trial: 0,
            in_glass_at_reading_g: BTreeMap::new(),
            trace: PourTrace::default(),
        }
    }

    /// Connects both devices at `now_s`: the scale reports itself, the arm its pose and
    /// that it is ready.
    pub fn connect(&mut self, now_s: f64) {
        self.push(now_s, Event::Scale(ScaleEvent::Connected { device: "simulated MT-SICS scale SN 0001".into() }));
        self.push(now_s, Event::Robot(RobotEvent::Connected { pose: self.pose }));
        self.push(now_s, Event::Robot(RobotEvent::Ready));
    }

    /// The arm's pose (where it stands, or stood when its motion began).
    pub fn pose(&self) -> Pose {
        self.pose
    }

    fn push(&mut self, at: f64, event: Event) {
        self.order += 1;
        self.queue.push((at, self.order, event));
    }

    /// Queues `event` at `at_s` (fault injection in tests).
    pub fn inject(&mut self, at_s: f64, event: Event) {
        self.push(at_s, event);
    }

    /// Drops every queued event `drop` selects (a reply that never comes).
    pub fn discard(&mut self, drop: impl Fn(&Event) -> bool) {
        self.queue.retain(|(_, _, e)| !drop(e));
    }

    /// Where the running motion is at `now_s`, and the step reached.
    fn pose_at(&self, now_s: f64) -> Option<(Pose, usize)> {
        let r = self.running.as_ref()?;
        let n = r.trajectory.samples.len();
        if n == 0 {
            return None;
        }
        let k = if r.trajectory.dt_s > 0.0 { ((now_s - r.since_s) / r.trajectory.dt_s).max(0.0) as usize } else { 0 };
        let k = k.min(n - 1);
        Some((Pose::from_sample(&r.trajectory.samples[k]), k))
    }

    /// Halts the running motion at `now_s` (its pending events are dropped).
    fn halt(&mut self, now_s: f64) {
        if let Some((pose, k)) = self.pose_at(now_s) {
            if let Some(Running { motion: Motion::Trial(_), .. }) = &self.running {
                self.in_glass_g = self.trace.target.iter().take(k + 1).sum::<f64>() * self.cfg.fill_g;
            }
            self.pose = pose;
        }
        if let Some(r) = self.running.take() {
            self.queue.retain(|(_, _, e)| match e {
                Event::Robot(
                    RobotEvent::Done { id, .. }
                    | RobotEvent::Started { id }
                    | RobotEvent::Progress { id, .. }
                    | RobotEvent::Fault { id: Some(id), .. },
                ) => *id != r.id,
                _ => true,
            });
        }
    }

    /// Reacts to a command at time `now_s`; the resulting events are queued. Commands for
    /// the operator or the shell are ignored.
    pub fn handle(&mut self, cmd: &Command, now_s: f64) {
        match cmd {
            Command::Robot(c) => self.robot(c, now_s),
            Command::Scale(c) => self.scale(c, now_s),
            Command::Operator(_) | Command::Notice(_) => {}
        }
    }

    fn robot(&mut self, cmd: &RobotCommand, now_s: f64) {
        match cmd {
            RobotCommand::Upload { id, motion, trajectory } => {
                if self.estop || self.running.is_some() {
                    self.push(
                        now_s + 0.05,
                        Event::Robot(RobotEvent::Rejected {
                            id: *id,
                            reason: "arm busy".into(),
                            by: RefusedBy::Bridge,
                        }),
                    );
                    return;
                }
                self.uploaded = Some((*motion, trajectory.trajectory().clone()));
                self.push(now_s + 0.05, Event::Robot(RobotEvent::Accepted { id: *id }));
            }
            RobotCommand::Start { id, motion } => {
                let Some((_, traj)) = self.uploaded.take() else {
                    self.push(
                        now_s,
                        Event::Robot(RobotEvent::Fault {
                            id: Some(*id),
                            kind: FaultKind::RobotFault,
                            message: "no trajectory uploaded".into(),
                        }),
                    );
                    self.push(now_s + 0.2, Event::Robot(RobotEvent::Ready));
                    return;
                };
                let duration = traj.duration_s();
                let end = traj.last_pose().unwrap_or(self.pose);
                self.push(now_s, Event::Robot(RobotEvent::Started { id: *id }));
                let mut fault_at = None;
                if let Motion::Trial(trial) = motion {
                    self.last_trial = *trial;
                    let run = self.motions.entry(*trial).or_insert(0);
                    *run += 1;
                    if *run == 1 && self.cfg.sim.robot_fault_trials.contains(trial) {
                        fault_at = Some(now_s + duration / 2.0);
                    }
                    let col = |i: usize| -> Vec<f64> { traj.samples.iter().map(|s| s[i]).collect() };
                    let geom = &self.cfg.schedule.task.geometry;
                    if let Err(e) = pouring::simulate_into(geom, &col(1), &col(2), &col(3), traj.dt_s, &mut self.trace)
                    {
                        self.push(
                            now_s,
                            Event::Robot(RobotEvent::Fault {
                                id: Some(*id),
                                kind: FaultKind::RobotFault,
                                message: e.to_string(),
                            }),
                        );
                        self.push(now_s + 0.2, Event::Robot(RobotEvent::Ready));
                        return;
                    }
                    self.in_glass_g = self.trace.total_target() * self.cfg.fill_g;
                }
                self.running = Some(Running { id: *id, motion: *motion, since_s: now_s, trajectory: traj });
                match fault_at {
                    Some(at) => self.push(
                        at,
                        Event::Robot(RobotEvent::Fault {
                            id: Some(*id),
                            kind: FaultKind::RobotFault,
                            message: "servo alarm (simulated)".into(),
                        }),
                    ),
                    None => self.push(now_s + duration, Event::Robot(RobotEvent::Done { id: *id, pose: end })),
                }
            }
            RobotCommand::Stop { id } => {
                self.halt(now_s);
                self.push(now_s + 0.05, Event::Robot(RobotEvent::Stopped { id: *id, pose: self.pose }));
            }
            RobotCommand::EStop { .. } => {
                self.halt(now_s);
                self.estop = true;
                self.push(now_s, Event::Robot(RobotEvent::EStop));
            }
            RobotCommand::Reset { .. } => {
                if self.estop {
                    self.estop = false;
                    self.push(now_s + 0.1, Event::Robot(RobotEvent::EStopReleased));
                    self.push(now_s + 0.2, Event::Robot(RobotEvent::Connected { pose: self.pose }));
                    self.push(now_s + 0.2, Event::Robot(RobotEvent::Ready));
                }
            }
        }
    }

    /// Completes the running motion when its `Done` is delivered.
    fn delivered(&mut self, event: &Event) {
        match event {
            Event::Robot(RobotEvent::Done { id, pose }) if self.running.as_ref().is_some_and(|r| r.id == *id) => {
                self.pose = *pose;
                self.running = None;
            }
            Event::Robot(RobotEvent::Fault { id: Some(id), .. })
                if self.running.as_ref().is_some_and(|r| r.id == *id) =>
            {
                // the arm holds where the fault struck, and is ready again 0.2 s later
                let at = self.running.as_ref().map(|r| r.since_s + r.trajectory.duration_s() / 2.0).unwrap_or(0.0);
                self.halt(at);
                self.push(at + 0.2, Event::Robot(RobotEvent::Ready));
            }
            _ => {}
        }
    }

    fn scale(&mut self, cmd: &ScaleCommand, now_s: f64) {
        match cmd {
            ScaleCommand::Tare { id } => {
                self.in_glass_g = 0.0;
                self.push(now_s + 0.5, Event::Scale(ScaleEvent::Tared { id: *id, tare_g: SIM_GLASS_G }));
            }
            ScaleCommand::Read { id, mode } => {
                let trial = self.last_trial;
                let req = self.reading_requests.entry(trial).or_insert(0);
                *req += 1;
                if *req == 1 && self.cfg.sim.scale_timeout_trials.contains(&trial) {
                    return; // silence: the session's deadline fires
                }
                let n = self.readings_taken.entry(trial).or_insert(0);
                let k = *n;
                *n += 1;
                let mut r = rng::stream(self.cfg.seed ^ SIM_STREAM, trial as u64, k);
                let noise = (rng::uniform(&mut r) * 2.0 - 1.0) * self.cfg.sim.noise_g;
                let false_zero = self.cfg.sim.false_zero_one_in > 0
                    && rng::uniform(&mut r) < 1.0 / f64::from(self.cfg.sim.false_zero_one_in);
                let grams = if false_zero { 0.0 } else { ((self.in_glass_g + noise).max(0.0) * 10.0).round() / 10.0 };
                self.in_glass_at_reading_g.insert(trial, self.in_glass_g);
                self.push(now_s + 1.0, Event::Scale(ScaleEvent::Reading { id: *id, grams, stable: true, mode: *mode }));
            }
        }
    }

    /// The grams truly in the glass when trial `trial`'s last reading was taken: what the
    /// scale measured before its noise, rounding and false zeros (`None` if no reading was
    /// taken). Only a simulator knows this; experiments use it to tell a learner's cost
    /// from the scale's noise.
    pub fn in_glass_at_reading_g(&self, trial: usize) -> Option<f64> {
        self.in_glass_at_reading_g.get(&trial).copied()
    }

    /// Time of the next device event.
    pub fn next_time(&self) -> Option<f64> {
        self.queue.iter().map(|(t, o, _)| (*t, *o)).min_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1))).map(|x| x.0)
    }

    /// Removes and returns the next device event.
    pub fn pop(&mut self) -> Option<(f64, Event)> {
        let i = self
            .queue
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.0.total_cmp(&b.1.0).then(a.1.1.cmp(&b.1.1)))
            .map(|(i, _)| i)?;
        let (t, _, e) = self.queue.remove(i);
        self.delivered(&e);
        Some((t, e))
    }
}

/// What the scripted operator does with a prompt (answer it with
/// [`Prompt::answer`], or any other operator event; `None` = no answer).
pub type Operator<'a> = dyn FnMut(&Prompt, &Session) -> Option<OperatorEvent> + 'a;

/// What is done with every saved file (write it to disk, print progress, …); an error is
/// reported to the session as a failed save.
pub type SaveHook<'a> = dyn FnMut(&SessionFile) -> Result<(), String> + 'a;

/// One step the harness logged.
#[derive(Debug, Clone, PartialEq)]
pub enum Logged {
    /// A command the session emitted.
    Command(f64, Command),
    /// An event fed to the session (and whether it was accepted).
    Event(f64, Event, bool),
}

/// A session connected to simulated devices and a scripted operator, in virtual time.
pub struct Harness<'a> {
    /// The session under test; every event is fed to it at `now_s`.
    pub session: Session,
    /// The simulated robot and scale, built from the session's config; they carry out its commands.
    pub devices: SimDevices,
    /// Virtual session time (s); [`Harness::run`] moves it to the next event or deadline, not back.
    pub now_s: f64,
    /// Everything that happened, in order.
    pub log: Vec<Logged>,
    /// The file contents at every `Save`, with the number of events delivered before it
    /// (kept only when no save hook is set).
    pub saves: Vec<(usize, SessionFile)>,
    /// Called with every saved file instead of keeping it.
    pub save_hook: Option<Box<SaveHook<'a>>>,
    events_fed: usize,
    operator: Box<Operator<'a>>,
    pending: VecDeque<Event>,
}

impl<'a> Harness<'a> {
    /// Connects `session` to devices configured by its own config; the devices report
    /// that they are connected at the session's time.
    pub fn new(session: Session, operator: Box<Operator<'a>>) -> Self {
        let mut devices = SimDevices::new(session.config());
        devices.connect(session.now_s());
        Self {
            now_s: session.now_s(),
            session,
            devices,
            log: Vec::new(),
            saves: Vec::new(),
            save_hook: None,
            events_fed: 0,
            operator,
            pending: VecDeque::new(),
        }
    }

    /// Feeds one event now.
    pub fn feed(&mut self, event: Event) -> Result<(), SessionError> {
        let r = self.session.handle(event.clone(), self.now_s);
        self.log.push(Logged::Event(self.now_s, event, r.is_ok()));
        self.events_fed += 1;
        self.drain();
        r
    }

    /// Carries out the commands the session emitted.
    pub fn drain(&mut self) {
        while let Some(cmd) = self.session.poll_command() {
            self.log.push(Logged::Command(self.now_s, cmd.clone()));
            match &cmd {
                Command::Operator(p) => {
                    if let Some(ev) = (self.operator)(p, &self.session) {
                        self.pending.push_back(Event::Operator(ev));
                    }
                }
                Command::Notice(Notice::Save { id }) => {
                    let file = self.session.to_file(self.now_s);
                    let r = match &mut self.save_hook {
                        Some(hook) => hook(&file),
                        None => {
                            self.saves.push((self.events_fed, file));
                            Ok(())
                        }
                    };
                    self.pending.push_back(Event::Shell(match r {
                        Ok(()) => ShellEvent::Saved { id: *id },
                        Err(message) => ShellEvent::SaveFailed { id: *id, message },
                    }));
                }
                other => self.devices.handle(other, self.now_s),
            }
        }
    }

    /// Number of events fed so far.
    pub fn events_fed(&self) -> usize {
        self.events_fed
    }

    /// Runs until the session finishes or aborts, waits for an operator that does not
    /// answer, or `max_events` events were delivered. Returns the number of events
    /// delivered.
    pub fn run(&mut self, max_events: usize) -> usize {
        let mut n = 0;
        while n < max_events {
            self.drain();
            if let Some(ev) = self.pending.pop_front() {
                let _ = self.feed(ev);
                n += 1;
                continue;
            }
            if matches!(self.session.state(), State::Finished | State::Aborted) {
                break;
            }
            let device = self.devices.next_time();
            let deadline = self.session.poll_deadline();
            let next = match (device, deadline) {
                (Some(d), Some(l)) if l < d => Some((l, true)),
                (Some(d), _) => Some((d, false)),
                (None, Some(l)) => Some((l, true)),
                (None, None) => None,
            };
            let Some((t, is_deadline)) = next else { break };
            self.now_s = self.now_s.max(t);
            if is_deadline {
                let _ = self.feed(Event::Deadline);
            } else if let Some((_, ev)) = self.devices.pop() {
                let _ = self.feed(ev);
            }
            n += 1;
        }
        self.drain();
        n
    }

    /// Runs until `stop` holds for the session (checked after every event), or nothing
    /// more happens. Returns whether `stop` held.
    pub fn run_until(&mut self, stop: impl Fn(&Session) -> bool) -> bool {
        loop {
            if stop(&self.session) {
                return true;
            }
            if self.run(1) == 0 {
                return stop(&self.session);
            }
        }
    }
}

impl Harness<'static> {
    /// A headless run of `session` ([`headless_operator`]): started unless it has
    /// finished, then run until it finishes, aborts or waits for a person — the caller
    /// checks `session.state()`. An error is the start's refusal.
    pub fn headless_to_end(session: Session) -> Result<Self, SessionError> {
        let mut h = Harness::new(session, headless_operator());
        if h.session.state() != State::Finished {
            h.feed(Event::Operator(OperatorEvent::Start))?;
        }
        h.run(usize::MAX);
        Ok(h)
    }
}

/// The operator of a headless run: confirms preparation; accepts clean readings and
/// rejects flagged ones when asked. It does not answer faults: those that are safe to
/// retry the session's policy retries, the others wait for a person.
pub fn headless_operator() -> Box<Operator<'static>> {
    Box::new(|p: &Prompt, _s: &Session| match &p.kind {
        PromptKind::PrepareTrial { .. } => Some(p.answer(Answer::BottleRefilled)),
        PromptKind::DecideReading { grams: Some(_), flags, .. } if flags.is_empty() => {
            Some(p.answer(Answer::AcceptReading))
        }
        PromptKind::DecideReading { .. } | PromptKind::ConfirmReading { .. } => Some(p.answer(Answer::RejectReading)),
        PromptKind::Fault { .. } => None,
    })
}
