//! The one wall-clock runner: it owns a [`Session`] and its [`Devices`] on a worker
//! thread, reads the clock, carries commands out, feeds events in, autosaves through a
//! [`Storage`], and talks to its front end over channels — operator events in (an
//! unbounded channel: few, and none may be lost), view snapshots out (a latest-value slot:
//! a front end that falls behind sees the newest snapshot, never a queue of stale ones,
//! and never slows the session down).
//!
//! Session time is the wall clock scaled by the [`Pace`] (1× on a real robot), or jumps
//! from event to event when running as fast as possible (simulated devices only). The
//! operator's think time is recorded because prompts and answers are stamped with that
//! clock.

use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::{Arc, Condvar, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pourlab::session::machine::{Session, State, describe};
use pourlab::session::protocol::{Command, Event, Notice, OperatorEvent, RobotCommand, ShellEvent};
use pourlab::session::view::{FieldCache, SessionView, ViewOptions};

use crate::config::LimitRow;
use crate::devices::{Devices, DevicesStatus};
use crate::storage::Storage;

/// How often real devices are polled and a live view is refreshed while the session waits
/// (s of wall time).
pub const POLL_INTERVAL_S: f64 = 0.02;

/// How session time relates to wall time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pace {
    /// `speed` seconds of session time per second of wall time (1 on a real robot).
    RealTime {
        /// Session seconds per wall second.
        speed: f64,
    },
    /// Jump from event to event (simulated devices only).
    AsFastAsPossible,
}

impl Pace {
    /// Wall time, for a real session.
    pub const REAL: Pace = Pace::RealTime { speed: 1.0 };
}

/// What a front end sends the runner.
#[derive(Debug, Clone, PartialEq)]
pub enum Control {
    /// An operator event for the session.
    Operator(OperatorEvent),
    /// A device event, as if the devices had sent it (tests, fault injection).
    Inject(Event),
    /// Change the pace from now on (a speed that is not finite and > 0 means [`Pace::REAL`]).
    SetPace(Pace),
    /// For a 3-D goal space: which φ slice of the value field to draw.
    FieldSlice(Option<f64>),
    /// Save the session file now (it is saved after every trial anyway).
    SaveNow,
    /// Stop: a running session is aborted (motion stopped, file saved, resumable), then the
    /// runner ends.
    Shutdown,
}

/// What the runner adds to the session's view.
#[derive(Debug, Clone, PartialEq)]
pub struct RunnerStatus {
    /// The pace in force at this snapshot (after any [`Control::SetPace`]).
    pub pace: Pace,
    /// Wall time since the runner started (s).
    pub wall_elapsed_s: f64,
    /// Where files are saved.
    pub storage: String,
    /// The devices and the state of their links, as of this snapshot.
    pub devices: DevicesStatus,
    /// The safety limits of every layer (session, hardware config, bridge) and the one in
    /// force for each field; empty for the in-process simulators.
    pub limits: Vec<LimitRow>,
    /// Saves that succeeded since the runner started: autosaves and [`Control::SaveNow`].
    pub saves: usize,
    /// The last save error, until a save succeeds.
    pub save_error: Option<String>,
    /// The last operator event the session refused, with its reason (for the front end
    /// to show).
    pub refused: Option<String>,
    /// Tool time from a decided trial to the next trajectory handed to the devices (ms),
    /// the last one and the largest.
    pub decision_to_upload_ms: Option<(f64, f64)>,
    /// The runner has ended (the session finished, was aborted, or was shut down).
    pub done: bool,
}

/// One published state: the session's view and the runner's status.
#[derive(Debug, Clone, PartialEq)]
pub struct Snapshot {
    /// Increases with every snapshot.
    pub revision: u64,
    /// What the session shows.
    pub view: SessionView,
    /// What the runner adds.
    pub runner: RunnerStatus,
}

/// A latest-value slot: publishing replaces, readers see the newest snapshot.
#[derive(Debug, Default)]
pub struct ViewSlot {
    latest: Mutex<Option<Arc<Snapshot>>>,
    changed: Condvar,
}

impl ViewSlot {
    fn publish(&self, s: Snapshot) {
        if let Ok(mut l) = self.latest.lock() {
            *l = Some(Arc::new(s));
            self.changed.notify_all();
        }
    }

    /// The newest snapshot, without waiting; `None` before the first one is published.
    pub fn latest(&self) -> Option<Arc<Snapshot>> {
        self.latest.lock().ok().and_then(|l| l.clone())
    }

    /// The newest snapshot once its revision is above `revision`, or `None` after
    /// `timeout`.
    pub fn wait_newer(&self, revision: u64, timeout: Duration) -> Option<Arc<Snapshot>> {
        let deadline = Instant::now() + timeout;
        let mut guard = self.latest.lock().ok()?;
        loop {
            if let Some(s) = guard.as_ref().filter(|s| s.revision > revision) {
                return Some(s.clone());
            }
            let left = deadline.checked_duration_since(Instant::now())?;
            guard = self.changed.wait_timeout(guard, left).ok()?.0;
        }
    }
}

/// How a runner starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunnerOptions {
    /// The pace the clock starts with; [`Control::SetPace`] changes it later.
    pub pace: Pace,
    /// Send `Start` to the session at once.
    pub start: bool,
}

/// The front end's side of a running runner.
pub struct RunnerHandle {
    controls: Sender<Control>,
    views: Arc<ViewSlot>,
    thread: Option<JoinHandle<Session>>,
}

impl RunnerHandle {
    /// Sends an operator event.
    pub fn send(&self, event: OperatorEvent) {
        let _ = self.controls.send(Control::Operator(event));
    }

    /// Sends any [`Control`]; silently dropped once the runner has ended.
    pub fn control(&self, c: Control) {
        let _ = self.controls.send(c);
    }

    /// A sender for controls (for a front end on another thread).
    pub fn sender(&self) -> Sender<Control> {
        self.controls.clone()
    }

    /// The view slot, shared, for a front end that waits for snapshots on another thread.
    pub fn views(&self) -> Arc<ViewSlot> {
        self.views.clone()
    }

    /// The newest snapshot, without waiting ([`ViewSlot::latest`]).
    pub fn latest(&self) -> Option<Arc<Snapshot>> {
        self.views.latest()
    }

    /// Waits for a snapshot newer than `revision`.
    pub fn wait_newer(&self, revision: u64, timeout: Duration) -> Option<Arc<Snapshot>> {
        self.views.wait_newer(revision, timeout)
    }

    /// True once the runner has ended.
    pub fn is_done(&self) -> bool {
        self.thread.as_ref().is_none_or(|t| t.is_finished())
    }

    /// Waits for the runner to end and returns the session.
    pub fn join(mut self) -> Result<Session, RunnerError> {
        self.thread.take().ok_or(RunnerError::Gone)?.join().map_err(|_| RunnerError::Panicked)
    }

    /// Shuts down (aborting a running session) and returns the session.
    pub fn shutdown(self) -> Result<Session, RunnerError> {
        let _ = self.controls.send(Control::Shutdown);
        self.join()
    }
}

impl Drop for RunnerHandle {
    fn drop(&mut self) {
        if let Some(t) = self.thread.take() {
            let _ = self.controls.send(Control::Shutdown);
            let _ = t.join();
        }
    }
}

/// Errors of joining a runner.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RunnerError {
    /// The worker thread panicked (a bug; the last autosave is on disk).
    #[error("the runner's worker thread panicked")]
    Panicked,
    /// The worker thread's handle was already taken by an earlier join.
    #[error("the runner was already joined")]
    Gone,
}

/// Starts a runner on a worker thread.
pub fn spawn(
    session: Session,
    devices: Box<dyn Devices>,
    storage: Box<dyn Storage>,
    opts: RunnerOptions,
) -> std::io::Result<RunnerHandle> {
    let (tx, rx) = mpsc::channel();
    let views = Arc::new(ViewSlot::default());
    let slot = views.clone();
    let thread = std::thread::Builder::new()
        .name("pourlab-session".into())
        .spawn(move || Worker::new(session, devices, storage, opts, rx, slot).run())?;
    Ok(RunnerHandle { controls: tx, views, thread: Some(thread) })
}

/// The session clock: wall time scaled by the pace from a base, or event to event.
#[derive(Debug, Clone, Copy)]
struct Clock {
    pace: Pace,
    base_session_s: f64,
    base: Instant,
}

impl Clock {
    fn now(&self, virtual_now: f64) -> f64 {
        match self.pace {
            Pace::RealTime { speed } => self.base_session_s + self.base.elapsed().as_secs_f64() * speed,
            Pace::AsFastAsPossible => virtual_now,
        }
    }

    fn rebase(&mut self, pace: Pace, now_s: f64) {
        *self = Clock { pace, base_session_s: now_s, base: Instant::now() };
    }
}

/// The worker: one session, its devices, its storage.
pub struct Worker {
    session: Session,
    devices: Box<dyn Devices>,
    storage: Box<dyn Storage>,
    controls: Receiver<Control>,
    views: Arc<ViewSlot>,
    clock: Clock,
    now_s: f64,
    started: Instant,
    revision: u64,
    status: RunnerStatus,
    field_slice: Option<f64>,
    /// The value field of the last view, drawn again while the learners stay as they are.
    field_cache: FieldCache,
    decided_at: Option<Instant>,
    last_publish: Instant,
    shutting_down: bool,
    controls_open: bool,
    start: bool,
}

impl Worker {
    /// A worker (run it on its own thread with [`Worker::run`], or step it in tests and
    /// benchmarks with [`Worker::step`]).
    pub fn new(
        session: Session,
        devices: Box<dyn Devices>,
        storage: Box<dyn Storage>,
        opts: RunnerOptions,
        controls: Receiver<Control>,
        views: Arc<ViewSlot>,
    ) -> Self {
        let now_s = session.now_s();
        let status = RunnerStatus {
            pace: opts.pace,
            wall_elapsed_s: 0.0,
            storage: storage.describe(),
            devices: devices.status(),
            limits: devices.limit_table(&session.config().safety),
            saves: 0,
            save_error: None,
            refused: None,
            decision_to_upload_ms: None,
            done: false,
        };
        Self {
            session,
            devices,
            storage,
            controls,
            views,
            clock: Clock { pace: opts.pace, base_session_s: now_s, base: Instant::now() },
            now_s,
            started: Instant::now(),
            revision: 0,
            status,
            field_slice: None,
            field_cache: FieldCache::default(),
            decided_at: None,
            last_publish: Instant::now(),
            shutting_down: false,
            controls_open: true,
            start: opts.start,
        }
    }

    /// The session as the worker last left it, for reading between steps.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// Runs to the end and returns the session.
    pub fn run(mut self) -> Session {
        self.devices.connect(self.now_s);
        if self.start && self.session.state() != State::Finished {
            self.feed(Event::Operator(OperatorEvent::Start));
        }
        self.publish();
        while self.step() {}
        self.status.done = true;
        self.publish();
        self.session
    }

    /// Hands `event` to the session now and carries out what it commands (saves
    /// included), as the loop does for every control and device event.
    pub fn deliver(&mut self, event: Event) {
        self.feed(event);
    }

    /// The runner's status (as the next snapshot will show it).
    pub fn status(&self) -> &RunnerStatus {
        &self.status
    }

    fn feed(&mut self, event: Event) {
        let before = self.session.trials().len();
        let r = self.session.handle(event.clone(), self.now_s);
        if let (Event::Operator(_), Err(e)) = (&event, &r) {
            self.status.refused = Some(format!("{}: {e}", describe(&event)));
        }
        if self.session.trials().len() > before {
            self.decided_at = Some(Instant::now());
        }
        self.pump();
    }

    /// Carries out what the session commanded.
    fn pump(&mut self) {
        while let Some(cmd) = self.session.poll_command() {
            match &cmd {
                Command::Robot(_) | Command::Scale(_) => {
                    if let (Command::Robot(RobotCommand::Upload { .. }), Some(t)) = (&cmd, self.decided_at.take()) {
                        let ms = t.elapsed().as_secs_f64() * 1e3;
                        let max = self.status.decision_to_upload_ms.map_or(ms, |(_, m)| m.max(ms));
                        self.status.decision_to_upload_ms = Some((ms, max));
                    }
                    self.devices.execute(&cmd, self.now_s);
                }
                Command::Notice(Notice::Save { id }) => {
                    let reply = match self.save() {
                        Ok(()) => ShellEvent::Saved { id: *id },
                        Err(message) => ShellEvent::SaveFailed { id: *id, message },
                    };
                    let _ = self.session.handle(Event::Shell(reply), self.now_s);
                }
                Command::Operator(_) | Command::Notice(_) => {}
            }
        }
    }

    fn publish(&mut self) {
        self.last_publish = Instant::now();
        self.revision += 1;
        self.status.wall_elapsed_s = self.started.elapsed().as_secs_f64();
        self.status.pace = self.clock.pace;
        // the drivers' link state (endpoint, connected or not, timeouts, discarded lines)
        self.status.devices = self.devices.status();
        self.status.limits = self.devices.limit_table(&self.session.config().safety);
        let opts = ViewOptions { field_slice_phi_rad: self.field_slice, now_s: Some(self.now_s) };
        self.views.publish(Snapshot {
            revision: self.revision,
            view: self.session.view_cached(&opts, &mut self.field_cache),
            runner: self.status.clone(),
        });
    }

    /// Saves the session as it is now and keeps the count and the last error in the
    /// status (a success clears the error): the autosave and the operator's "save now".
    fn save(&mut self) -> Result<(), String> {
        let file = self.session.to_file(self.now_s);
        match self.storage.save(&file) {
            Ok(()) => {
                self.status.saves += 1;
                self.status.save_error = None;
                Ok(())
            }
            Err(e) => {
                let message = format!("saving to {}: {e}", self.storage.describe());
                self.status.save_error = Some(message.clone());
                Err(message)
            }
        }
    }

    fn control(&mut self, c: Control) {
        match c {
            Control::Operator(e) => self.feed(Event::Operator(e)),
            Control::Inject(e) => self.feed(e),
            Control::SetPace(p) => {
                let p = match p {
                    Pace::RealTime { speed } if !(speed.is_finite() && speed > 0.0) => Pace::REAL,
                    other => other,
                };
                self.clock.rebase(p, self.now_s);
            }
            Control::FieldSlice(s) => self.field_slice = s,
            Control::SaveNow => {
                // the session asked for nothing: the outcome is the runner's status alone
                let _ = self.save();
            }
            Control::Shutdown => {
                self.shutting_down = true;
                if !self.session.state().is_terminal() {
                    self.feed(Event::Operator(OperatorEvent::Abort));
                }
            }
        }
    }

    /// One turn: wait for the next control, device event or deadline, handle it, publish.
    /// Returns `false` when the runner is done.
    pub fn step(&mut self) -> bool {
        if self.session.save_request().is_none() && (self.session.state().is_terminal() || self.shutting_down) {
            return false;
        }
        let due = [self.session.poll_deadline(), self.devices.next_event_s()].into_iter().flatten().reduce(f64::min);
        // wait for a control until the next thing is due (or a poll interval passes)
        let got = match self.clock.pace {
            Pace::AsFastAsPossible => match self.controls.try_recv() {
                Ok(c) => Some(c),
                Err(TryRecvError::Empty) if due.is_some() => None,
                Err(e) => self.wait(Duration::from_secs_f64(POLL_INTERVAL_S), e == TryRecvError::Disconnected),
            },
            Pace::RealTime { speed } => {
                let wall = due.map_or(POLL_INTERVAL_S, |t| ((t - self.clock.now(self.now_s)) / speed).max(0.0));
                self.wait(Duration::from_secs_f64(wall.min(POLL_INTERVAL_S)), false)
            }
        };
        let state = self.session.state();
        if let Pace::RealTime { .. } = self.clock.pace {
            self.now_s = self.clock.now(self.now_s).max(self.now_s);
        }
        match got {
            Some(c) => self.control(c),
            None => {
                if self.clock.pace == Pace::AsFastAsPossible {
                    self.now_s = due.map_or(self.now_s, |t| t.max(self.now_s));
                }
                while let Some(ev) = self.devices.poll_event(self.now_s) {
                    self.feed(ev);
                }
                if self.session.poll_deadline().is_some_and(|d| d <= self.now_s) {
                    self.feed(Event::Deadline);
                }
            }
        }
        // as fast as possible, a view per state change or per 15 ms is plenty
        let fast = self.clock.pace == Pace::AsFastAsPossible;
        if !fast || self.session.state() != state || self.last_publish.elapsed() >= Duration::from_millis(15) {
            self.publish();
        }
        true
    }

    fn wait(&mut self, timeout: Duration, disconnected: bool) -> Option<Control> {
        if disconnected || !self.controls_open {
            self.controls_open = false;
            std::thread::sleep(timeout.min(Duration::from_millis(1)));
            return None;
        }
        match self.controls.recv_timeout(timeout) {
            Ok(c) => Some(c),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => {
                self.controls_open = false;
                None
            }
        }
    }
}
