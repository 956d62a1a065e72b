//! Simulated devices and a harness that connects them to a [`Session`] in virtual time,
//! in the spirit of quinn-proto's test `Pair`.
//!
//! The simulated robot executes a trajectory in the pouring model; the simulated scale
//! reports the grams in the glass with uniform noise of ±`noise_g` and, once in
//! `false_zero_one_in` readings, a false zero (RAS §3.3). Every random draw comes from
//! `rng::stream(seed ^ SIM, trial, reading_number)`, so a resumed session sees exactly
//! the readings an uninterrupted one would have seen.

use std::collections::BTreeMap;

use super::config::SessionConfig;
use super::file::SessionFile;
use super::machine::{
    Command, Event, OperatorEvent, Prompt, RobotEvent, ScaleEvent, Session, SessionError, Trajectory,
};
use crate::pouring::{self, PourTrace};
use crate::rng;

const SIM_STREAM: u64 = 0x5349_4D5F_5343_414C;

/// The simulated robot and scale.
#[derive(Debug, Clone)]
pub struct SimDevices {
    cfg: SessionConfig,
    queue: Vec<(f64, u64, Event)>,
    order: u64,
    uploaded: Option<(usize, Trajectory)>,
    in_glass_g: f64,
    readings_taken: BTreeMap<usize, u64>,
    motions: BTreeMap<usize, u32>,
    reading_requests: BTreeMap<usize, u32>,
    trace: PourTrace,
}

impl SimDevices {
    /// Devices behaving as `cfg.sim` says.
    pub fn new(cfg: &SessionConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            queue: Vec::new(),
            order: 0,
            uploaded: None,
            in_glass_g: 0.0,
            readings_taken: BTreeMap::new(),
            motions: BTreeMap::new(),
            reading_requests: BTreeMap::new(),
            trace: PourTrace::default(),
        }
    }

    fn push(&mut self, at: f64, event: Event) {
        self.order += 1;
        self.queue.push((at, self.order, event));
    }

    /// Reacts to a command at time `now_s`; the resulting events are queued.
    pub fn handle(&mut self, cmd: &Command, now_s: f64) {
        match cmd {
            Command::TareScale => {
                self.in_glass_g = 0.0;
                self.push(now_s + 0.5, Event::Scale(ScaleEvent::Tared));
            }
            Command::SendTrajectory { trial, trajectory } => {
                self.uploaded = Some((*trial, trajectory.clone()));
                self.push(now_s + 0.05, Event::Robot(RobotEvent::Accepted));
            }
            Command::StartMotion { trial } => {
                let run = self.motions.entry(*trial).or_insert(0);
                *run += 1;
                let first_run = *run == 1;
                let Some((_, traj)) = self.uploaded.clone() else {
                    self.push(now_s, Event::Robot(RobotEvent::Fault { message: "no trajectory uploaded".into() }));
                    return;
                };
                let duration = traj.duration_s();
                if first_run && self.cfg.sim.robot_fault_trials.contains(trial) {
                    self.push(
                        now_s + duration / 2.0,
                        Event::Robot(RobotEvent::Fault { message: "servo alarm (simulated)".into() }),
                    );
                    return;
                }
                let y: Vec<f64> = traj.samples.iter().map(|s| s[1]).collect();
                let z: Vec<f64> = traj.samples.iter().map(|s| s[2]).collect();
                let phi: Vec<f64> = traj.samples.iter().map(|s| s[3]).collect();
                let geom = &self.cfg.schedule.task.geometry;
                match pouring::simulate_into(geom, &y, &z, &phi, traj.dt_s, &mut self.trace) {
                    Ok(()) => {
                        self.in_glass_g = self.trace.total_target() * self.cfg.fill_g;
                        self.push(now_s + duration, Event::Robot(RobotEvent::Done));
                    }
                    Err(e) => self.push(now_s, Event::Robot(RobotEvent::Fault { message: e.to_string() })),
                }
            }
            Command::StopMotion => {
                self.queue.retain(|(_, _, e)| !matches!(e, Event::Robot(RobotEvent::Done)));
            }
            Command::RequestReading { trial } => {
                let req = self.reading_requests.entry(*trial).or_insert(0);
                *req += 1;
                if *req == 1 && self.cfg.sim.scale_timeout_trials.contains(trial) {
                    return; // silence: the session's deadline fires
                }
                let n = self.readings_taken.entry(*trial).or_insert(0);
                let k = *n;
                *n += 1;
                let mut r = rng::stream(self.cfg.seed ^ SIM_STREAM, *trial as u64, k);
                let noise = (rng::uniform(&mut r) * 2.0 - 1.0) * self.cfg.sim.noise_g;
                let false_zero = self.cfg.sim.false_zero_one_in > 0
                    && rng::uniform(&mut r) < 1.0 / f64::from(self.cfg.sim.false_zero_one_in);
                let grams = if false_zero { 0.0 } else { ((self.in_glass_g + noise).max(0.0) * 10.0).round() / 10.0 };
                self.push(now_s + 1.0, Event::Scale(ScaleEvent::Reading { grams, stable: true }));
            }
            Command::Prompt(_) | Command::LearnersUpdated { .. } | Command::Save | Command::Finished => {}
        }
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
        Some((t, e))
    }
}

/// What the scripted operator does with a prompt.
pub type Operator<'a> = dyn FnMut(&Prompt, &Session) -> Option<OperatorEvent> + 'a;

/// What is done with every saved file (write it to disk, print progress, …).
pub type SaveHook<'a> = dyn FnMut(&SessionFile) + 'a;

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
    /// The session.
    pub session: Session,
    /// The devices.
    pub devices: SimDevices,
    /// Virtual time (s).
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
    pending_operator: Vec<OperatorEvent>,
}

impl<'a> Harness<'a> {
    /// Connects `session` to devices configured by its own config.
    pub fn new(session: Session, operator: Box<Operator<'a>>) -> Self {
        let devices = SimDevices::new(session.config());
        Self {
            now_s: session.now_s(),
            session,
            devices,
            log: Vec::new(),
            saves: Vec::new(),
            save_hook: None,
            events_fed: 0,
            operator,
            pending_operator: Vec::new(),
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

    fn drain(&mut self) {
        while let Some(cmd) = self.session.poll_command() {
            self.log.push(Logged::Command(self.now_s, cmd.clone()));
            match &cmd {
                Command::Prompt(p) => {
                    if let Some(ev) = (self.operator)(p, &self.session) {
                        self.pending_operator.push(ev);
                    }
                }
                Command::Save => {
                    let file = self.session.to_file(self.now_s);
                    match &mut self.save_hook {
                        Some(hook) => hook(&file),
                        None => self.saves.push((self.events_fed, file)),
                    }
                }
                other => self.devices.handle(other, self.now_s),
            }
        }
    }

    /// Number of events fed so far.
    pub fn events_fed(&self) -> usize {
        self.events_fed
    }

    /// Runs until the session finishes, waits for an operator that does not answer, or
    /// `max_events` events were delivered. Returns the number of events delivered.
    pub fn run(&mut self, max_events: usize) -> usize {
        let mut n = 0;
        while n < max_events {
            self.drain();
            if self.session.state() == super::machine::State::Finished {
                break;
            }
            if !self.pending_operator.is_empty() {
                let ev = self.pending_operator.remove(0);
                let _ = self.feed(Event::Operator(ev));
                n += 1;
                continue;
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
}

/// The operator of a headless run: confirms preparation, retries after faults; readings
/// are decided by the session's policy.
pub fn headless_operator() -> Box<Operator<'static>> {
    Box::new(|p: &Prompt, _s: &Session| match p {
        Prompt::PrepareTrial { .. } => Some(OperatorEvent::BottleRefilled),
        Prompt::Fault { .. } => Some(OperatorEvent::RetryTrial),
        Prompt::DecideReading { grams: Some(_), flags, .. } if flags.is_empty() => Some(OperatorEvent::AcceptReading),
        Prompt::DecideReading { .. } => Some(OperatorEvent::RejectReading),
        Prompt::TiltGivenUp { .. } | Prompt::Paused => None,
    })
}
