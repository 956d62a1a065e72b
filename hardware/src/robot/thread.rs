//! The threaded shell of the bridge client: [`RobotClient`] owns the socket in a worker
//! thread, connects (and reconnects) to the bridge, pumps the bytes through a
//! [`ClientCore`] and hands its events to the session. Everything the client decides is
//! the core's (`super`); this file only moves bytes and time.

use std::collections::VecDeque;
use std::io::{Read, Write};
use std::net::{Shutdown, TcpStream};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pourlab::session::fault::{FaultKind, LinkCause};
use pourlab::session::protocol::{RefusedBy, RobotCommand, RobotEvent};
use pourlab::session::safety::SafetyLimits;

use super::{ClientCore, LinkState, RobotSettings};
use crate::devices::LinkPhase;

/// What the worker thread waits for.
enum Input {
    Command(RobotCommand),
    Connect(u64, std::io::Result<TcpStream>),
    Bytes(u64, Vec<u8>),
    Closed(u64, LinkCause),
    Shutdown,
}

/// What a client checks of the bridge at connect, beyond the protocol.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Expect {
    /// The session's pace (session seconds per wall second): the bridge must declare it.
    pub time_scale: Option<f64>,
    /// The session's gate: the bridge's `LIMITS` may not be tighter.
    pub session_limits: Option<SafetyLimits>,
}

/// The robot client over TCP: a worker thread connects to the bridge (retrying every
/// `reconnect_interval_s`), runs the handshake, pumps lines through a [`ClientCore`], and
/// reconnects when the link is lost (reporting `Disconnected` once per lost link).
/// Dropping it closes the connection and joins the worker.
pub struct RobotClient {
    addr: String,
    tx: Option<Sender<Input>>,
    events: Receiver<RobotEvent>,
    local: Mutex<VecDeque<RobotEvent>>,
    status: Arc<Mutex<Shared>>,
    worker: Option<JoinHandle<()>>,
    not_started: Option<String>,
}

impl RobotClient {
    /// A client without a thread: it reports one `Fault` saying `why` and refuses every
    /// command.
    fn not_started(addr: String, events: Receiver<RobotEvent>, status: Arc<Mutex<Shared>>, why: String) -> RobotClient {
        let first = RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message: why.clone() };
        RobotClient {
            addr,
            tx: None,
            events,
            local: Mutex::new(VecDeque::from([first])),
            status,
            worker: None,
            not_started: Some(why),
        }
    }

    /// Starts a client of the bridge at `addr` (`"host:port"`) that re-checks uploads
    /// against `limits`. With invalid limits or settings no thread starts: the client
    /// reports one `Fault` saying why, refuses every command, and [`Self::describe`]
    /// says so.
    pub fn spawn(addr: String, limits: SafetyLimits, settings: RobotSettings) -> RobotClient {
        Self::spawn_expecting(addr, limits, settings, Expect::default())
    }

    /// [`Self::spawn`], refusing a bridge whose declared time scale is not `expect`'s
    /// ([`ClientCore::expect_time_scale`]) or whose `LIMITS` are tighter than the session's
    /// ([`ClientCore::expect_session_limits`]).
    pub fn spawn_expecting(addr: String, limits: SafetyLimits, settings: RobotSettings, expect: Expect) -> RobotClient {
        let (events_tx, events) = mpsc::channel();
        let status = Arc::new(Mutex::new(Shared {
            phase: LinkPhase::Connecting,
            text: format!("PA-10 bridge at {addr}: starting"),
            bridge_limits: None,
        }));
        let core = match ClientCore::new(limits, settings) {
            Ok(mut core) => {
                if let Some(t) = expect.time_scale {
                    core.expect_time_scale(t);
                }
                if let Some(l) = expect.session_limits {
                    core.expect_session_limits(l);
                }
                core
            }
            Err(e) => {
                let why = format!("robot client not started: {e}");
                set_status(&status, format!("PA-10 bridge at {addr}: {why}"));
                lock(&status).phase = LinkPhase::NotStarted;
                return Self::not_started(addr, events, status, why);
            }
        };
        let (tx, rx) = mpsc::channel();
        let worker = {
            let (addr, tx, status) = (addr.clone(), tx.clone(), status.clone());
            let (panic_events, panic_status) = (events_tx.clone(), status.clone());
            std::thread::Builder::new().name("robot-client".into()).spawn(move || {
                let worker = std::panic::AssertUnwindSafe(|| Worker::new(addr, core, rx, tx, events_tx, status).run());
                if let Err(payload) = std::panic::catch_unwind(worker) {
                    // never a silent hang: the session is told, and every later command is
                    // refused because the worker's channel is gone
                    let what = crate::panic_text(payload.as_ref());
                    let message = format!("the robot client's thread failed ({what}); the link is closed");
                    set_status(&panic_status, format!("PA-10 bridge: {message}"));
                    lock(&panic_status).phase = LinkPhase::Stopped;
                    let _ = panic_events.send(RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message });
                    let _ = panic_events
                        .send(RobotEvent::Disconnected { cause: LinkCause::DriverFailed { message: what } });
                }
            })
        };
        match worker {
            Ok(handle) => RobotClient {
                addr,
                tx: Some(tx),
                events,
                local: Mutex::new(VecDeque::new()),
                status,
                worker: Some(handle),
                not_started: None,
            },
            Err(e) => Self::not_started(
                addr,
                events,
                status,
                format!("robot client not started: cannot start its thread: {e}"),
            ),
        }
    }

    /// Where the link is, as the worker last published it.
    pub fn phase(&self) -> LinkPhase {
        lock(&self.status).phase
    }

    /// The bridge's own limits, once it sent `LIMITS`.
    pub fn bridge_limits(&self) -> Option<SafetyLimits> {
        lock(&self.status).bridge_limits.clone()
    }

    /// The bridge's address (`"host:port"`), as given to [`RobotClient::spawn`].
    pub fn addr(&self) -> &str {
        &self.addr
    }

    /// Hands a command to the worker (never blocks). If the worker is not running, the
    /// command is refused at once (`Rejected` for an upload, `Fault` otherwise).
    pub fn send(&self, cmd: &RobotCommand) {
        let refused = match &self.tx {
            Some(tx) => tx.send(Input::Command(cmd.clone())).err().map(|_| "robot client worker ended".to_string()),
            None => Some(self.not_started.clone().unwrap_or_else(|| "robot client not started".into())),
        };
        if let Some(why) = refused {
            let ev = match cmd {
                RobotCommand::Upload { id, .. } => {
                    RobotEvent::Rejected { id: *id, reason: format!("client: {why}"), by: RefusedBy::Client }
                }
                RobotCommand::Start { id, .. }
                | RobotCommand::Stop { id }
                | RobotCommand::EStop { id }
                | RobotCommand::Reset { id } => {
                    RobotEvent::Fault { id: Some(*id), kind: FaultKind::RobotDisconnected, message: why }
                }
            };
            lock(&self.local).push_back(ev);
        }
    }

    /// The next event, if one is waiting.
    pub fn try_event(&self) -> Option<RobotEvent> {
        if let Some(ev) = lock(&self.local).pop_front() {
            return Some(ev);
        }
        self.events.try_recv().ok()
    }

    /// The next event, waiting up to `d` for one.
    pub fn recv_event_timeout(&self, d: Duration) -> Option<RobotEvent> {
        if let Some(ev) = lock(&self.local).pop_front() {
            return Some(ev);
        }
        self.events.recv_timeout(d).ok()
    }

    /// One line about the link for logs and the hardware panel.
    pub fn describe(&self) -> String {
        lock(&self.status).text.clone()
    }
}

impl Drop for RobotClient {
    fn drop(&mut self) {
        if let Some(tx) = self.tx.take() {
            let _ = tx.send(Input::Shutdown);
        }
        if let Some(h) = self.worker.take() {
            let _ = h.join();
        }
    }
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    match m.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

/// What the worker publishes for the client's owner.
struct Shared {
    /// The link's phase, from the core at each publish; read by [`RobotClient::phase`].
    phase: LinkPhase,
    /// The status line for logs, rewritten at each publish; read by [`RobotClient::describe`].
    text: String,
    /// The bridge's `LIMITS` as the core last had them; read by [`RobotClient::bridge_limits`].
    bridge_limits: Option<SafetyLimits>,
}

fn set_status(status: &Mutex<Shared>, s: String) {
    lock(status).text = s;
}

/// The worker thread's state.
struct Worker {
    addr: String,
    core: ClientCore,
    rx: Receiver<Input>,
    tx: Sender<Input>,
    events: Sender<RobotEvent>,
    status: Arc<Mutex<Shared>>,
    epoch: Instant,
    attempt: u64,
    stream: Option<TcpStream>,
    reader: Option<JoinHandle<()>>,
}

/// What the worker does next.
enum Next {
    Continue,
    Quit,
}

impl Worker {
    fn new(
        addr: String,
        core: ClientCore,
        rx: Receiver<Input>,
        tx: Sender<Input>,
        events: Sender<RobotEvent>,
        status: Arc<Mutex<Shared>>,
    ) -> Self {
        Self { addr, core, rx, tx, events, status, epoch: Instant::now(), attempt: 0, stream: None, reader: None }
    }

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn run(mut self) {
        loop {
            if let Next::Quit = self.connect() {
                break;
            }
            if self.stream.is_some()
                && let Next::Quit = self.pump()
            {
                break;
            }
            self.close_stream();
            self.tick();
            if let Next::Quit = self.idle(self.core.settings().reconnect_interval_s) {
                break;
            }
        }
        self.close_stream();
        self.publish();
    }

    /// Lets the core see the time (the connect deadline while down) and publishes.
    fn tick(&mut self) {
        let now = self.now();
        self.core.handle_timeout(now);
        self.publish();
    }

    /// Forwards events and refreshes the status line.
    fn publish(&mut self) {
        // the state first: whoever gets an event sees the state that goes with it
        {
            let mut shared = lock(&self.status);
            shared.phase = match self.core.link() {
                LinkState::Down => LinkPhase::Down,
                LinkState::Handshake => LinkPhase::Connecting,
                LinkState::Up => LinkPhase::Up,
            };
            shared.text = format!("{} at {}", self.core.describe(), self.addr);
            shared.bridge_limits = self.core.bridge_limits().cloned();
        }
        while let Some(ev) = self.core.poll_event() {
            let _ = self.events.send(ev);
        }
    }

    /// Handles an input that is not about the current connection.
    fn other(&mut self, input: Input) -> Next {
        match input {
            Input::Command(c) => {
                let now = self.now();
                self.core.command(&c, now);
                Next::Continue
            }
            Input::Shutdown => Next::Quit,
            // From an earlier connection or attempt.
            Input::Connect(..) | Input::Bytes(..) | Input::Closed(..) => Next::Continue,
        }
    }

    /// Waits `wait_s` while taking commands (refused while down).
    fn idle(&mut self, wait_s: f64) -> Next {
        let until_s = self.now() + wait_s;
        loop {
            let now = self.now();
            if now >= until_s {
                return Next::Continue;
            }
            // wake for the core's deadlines too (the connect deadline of an outage)
            let wake_s = self.core.poll_timeout().map_or(until_s, |t| t.min(until_s));
            let left = Duration::try_from_secs_f64((wake_s - now).clamp(0.0, wait_s)).unwrap_or(Duration::ZERO);
            match self.rx.recv_timeout(left) {
                Ok(input) => {
                    if let Next::Quit = self.other(input) {
                        return Next::Quit;
                    }
                    self.publish();
                }
                Err(RecvTimeoutError::Timeout) => self.tick(),
                Err(RecvTimeoutError::Disconnected) => return Next::Quit,
            }
        }
    }

    /// One connection attempt on a helper thread (so that shutdown is never held up).
    fn connect(&mut self) -> Next {
        self.attempt += 1;
        let attempt = self.attempt;
        let (addr, tx) = (self.addr.clone(), self.tx.clone());
        let timeout = Duration::try_from_secs_f64(self.core.settings().connect_timeout_s).unwrap_or(Duration::ZERO);
        let spawned = std::thread::Builder::new().name("robot-connect".into()).spawn(move || {
            let _ = tx.send(Input::Connect(attempt, crate::link::connect_tcp(&addr, timeout)));
        });
        if let Err(e) = spawned {
            self.core.note_problem(format!("cannot start a connection thread: {e}"));
            return Next::Continue;
        }
        loop {
            match self.rx.recv() {
                Ok(Input::Connect(n, result)) if n == attempt => {
                    match result {
                        Ok(stream) => self.start(stream),
                        Err(e) => self.core.note_problem(format!("cannot connect to {}: {e}", self.addr)),
                    }
                    self.tick();
                    return Next::Continue;
                }
                Ok(input) => {
                    if let Next::Quit = self.other(input) {
                        return Next::Quit;
                    }
                    self.publish();
                }
                Err(_) => return Next::Quit,
            }
        }
    }

    fn start(&mut self, stream: TcpStream) {
        let _ = stream.set_nodelay(true);
        let write_timeout =
            Duration::try_from_secs_f64(self.core.settings().watchdog_s.max(0.05)).unwrap_or(Duration::from_secs(1));
        let _ = stream.set_write_timeout(Some(write_timeout));
        let reading = match stream.try_clone() {
            Ok(r) => r,
            Err(e) => {
                self.core.note_problem(format!("cannot read from {}: {e}", self.addr));
                return;
            }
        };
        let (tx, attempt) = (self.tx.clone(), self.attempt);
        let reader =
            std::thread::Builder::new().name("robot-reader".into()).spawn(move || read_loop(reading, tx, attempt));
        match reader {
            Ok(h) => self.reader = Some(h),
            Err(e) => {
                self.core.note_problem(format!("cannot start a reader thread: {e}"));
                return;
            }
        }
        self.stream = Some(stream);
        let now = self.now();
        self.core.connected(now);
    }

    fn close_stream(&mut self) {
        if let Some(s) = self.stream.take() {
            let _ = s.shutdown(Shutdown::Both);
        }
        if let Some(h) = self.reader.take() {
            let _ = h.join();
        }
    }

    /// Pumps one connection until it ends.
    fn pump(&mut self) -> Next {
        loop {
            self.flush();
            self.publish();
            if self.core.poll_close().is_some() || self.core.link() == LinkState::Down {
                return Next::Continue;
            }
            let now = self.now();
            let wait_s = self.core.poll_timeout().map_or(0.1, |t| (t - now).clamp(0.0, 0.1));
            match self.rx.recv_timeout(Duration::from_secs_f64(wait_s)) {
                Ok(Input::Bytes(n, bytes)) if n == self.attempt => {
                    let now = self.now();
                    self.core.receive(&bytes, now);
                }
                Ok(Input::Closed(n, cause)) if n == self.attempt => self.core.connection_lost(cause),
                Ok(input) => {
                    if let Next::Quit = self.other(input) {
                        return Next::Quit;
                    }
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return Next::Quit,
            }
            let now = self.now();
            self.core.handle_timeout(now);
        }
    }

    /// Writes every queued line.
    fn flush(&mut self) {
        let mut out = Vec::new();
        while let Some(line) = self.core.poll_transmit() {
            out.extend_from_slice(line.as_bytes());
            out.push(b'\n');
        }
        if out.is_empty() {
            return;
        }
        let result = match self.stream.as_mut() {
            Some(s) => s.write_all(&out).and_then(|()| s.flush()),
            None => Err(std::io::Error::new(std::io::ErrorKind::NotConnected, "no connection")),
        };
        if let Err(e) = result {
            self.core.connection_lost(LinkCause::io(e.kind(), format!("cannot write: {e}")));
        }
    }
}

/// The typed cause of a line the client could not read.
fn read_loop(mut stream: TcpStream, tx: Sender<Input>, attempt: u64) {
    let mut buf = [0u8; 4096];
    loop {
        match stream.read(&mut buf) {
            Ok(0) => {
                let _ = tx.send(Input::Closed(attempt, LinkCause::Closed));
                return;
            }
            Ok(n) => {
                if tx.send(Input::Bytes(attempt, buf[..n].to_vec())).is_err() {
                    return;
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => {
                let _ = tx.send(Input::Closed(attempt, LinkCause::io(e.kind(), format!("cannot read: {e}"))));
                return;
            }
        }
    }
}
