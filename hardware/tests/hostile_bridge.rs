//! Whole sessions against hostile robot bridges: a scripted bridge on an ephemeral loopback
//! port runs a minimal, correct bridge state machine (`hardware/PROTOCOL.md`: modes,
//! handshake, upload, start, progress, done, stop, reset, heartbeats) and a
//! [`Misbehaviour`] changes it — a fault that never clears, a `DONE` before the `START`, a
//! `DONE` at an absurd pose, an `ERR` for the request in flight, no `WELCOME`, a reconnect
//! storm, a megabyte line, bytes that are not UTF-8, silence, an unknown fault code. The
//! real [`RobotClient`](pourlab_hardware::robot::RobotClient) (inside `HardwareDevices`),
//! the wall-clock runner and the session talk to it, with a well-behaved simulated scale
//! on another port and a scripted operator on the runner's channels.
//!
//! The bridge keeps a **wire log**: every line the client sent, with the bridge's mode at
//! the moment it was read, and every line it sent. Every test checks:
//!
//! * (a) no `TRAJ` or `START` reached the bridge while its mode was not `READY` (from the
//!   wire log: the client's third gate and the session's own);
//! * (b) no trial is recorded `Accepted` unless the bridge sent `STARTED` and a genuine
//!   `DONE` for the last `START` of that trial. The bridge pours the grams into the glass
//!   when it *accepts* an upload, so a session that took a reading after a motion it never
//!   saw would weigh a good pour and accept it: (b) would catch it;
//! * (c) the cause is in the session's record (and in the last saved file) and in the prompt
//!   the operator got;
//! * (d) the run reaches a fault prompt for a person, or its trials, within a deadline
//!   ([`DEADLINE`], an upper bound that ends as soon as the event comes).
//!
//! Session time runs [`TIME_SCALE`]× faster than the wall clock, and so do the bridge's
//! motions; link timings (heartbeats, watchdogs, the times a fault takes to clear) are wall
//! seconds, as on the real bridge.

use std::io::{ErrorKind, Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::fault::FaultKind;
use pourlab::session::file::SessionFile;
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{
    Action, Answer, Command, Event, Motion, OperatorEvent, Prompt, PromptKind, RequestId, RobotCommand,
};
use pourlab::session::record::{DecidedBy, Decision, FaultRecord, TrialStatus};
use pourlab::session::safety::{Pose, SafetyLimits, Trajectory, check};
use pourlab_hardware::bench::Bench;
use pourlab_hardware::bridge::{
    ArmMode, BridgeMsg, CARTESIAN_VERSION, ClientMsg, ErrorCode, FaultCode, LineBuffer, parse_client, request_id_hint,
};
use pourlab_hardware::config::HardwareConfig;
use pourlab_hardware::devices::{Devices, HardwareDevices};
use pourlab_hardware::faults::FaultSpec;
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::sim_scale::{SCALE_FAULTS, ScaleSim, serve_scale_tcp};
use pourlab_hardware::storage::MemoryStorage;

/// Session time and the bridge's motions run this much faster than the wall clock.
const TIME_SCALE: f64 = 10.0;
/// What the bridge pours into the glass when it accepts an upload (g): a good pour.
const POUR_G: f64 = 100.0;
/// A trajectory at least this long (s) is a pour; the moves back to the start pose are
/// shorter.
const POUR_MIN_S: f64 = 3.0;
/// The bridge's heartbeat and progress intervals (s of wall time).
const HEARTBEAT_S: f64 = 0.1;
const PROGRESS_S: f64 = 0.1;
/// Upper bound on one run (wall time); every run ends far earlier when things work.
const DEADLINE: Duration = Duration::from_secs(60);
/// A fault prompt is acted on once it has been in force this long (wall), so that the
/// operator answers the prompt a person would see, not one replaced a moment later.
const PROMPT_SETTLE: Duration = Duration::from_millis(500);

// ------------------------------------------------------------------------------------
// The scripted bridge
// ------------------------------------------------------------------------------------

/// Where a misbehaving `DONE` says the arm is.
#[derive(Debug, Clone, PartialEq)]
enum BadPose {
    /// `1e308 -1e308 1e308`.
    Absurd,
    /// The trajectory's last sample, `dy_m` off in y.
    Off { dy_m: f64 },
}

/// When raw bytes are sent.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Trigger {
    /// Instead of the answer to the first upload (`ACCEPTED`).
    FirstEnd,
    /// Halfway through the first motion, instead of a `PROGRESS`.
    MidFirstMotion,
}

/// How the scripted bridge departs from the protocol (or tests its edges).
#[derive(Debug, Clone, PartialEq)]
enum Misbehaviour {
    /// None: a correct bridge.
    None,
    /// Halfway through the first motion: `PROGRESS` with the holding pose, then
    /// `FAULT <start id> SERVO_ALARM …`; mode `FAULT`; `READY` after `clear_after_s` (wall),
    /// or never (and the fault survives a reconnect: the alarm is physical).
    FaultDuringStart { clear_after_s: Option<f64> },
    /// `after_s` after the first `DONE` of a pour (a trajectory of at least [`POUR_MIN_S`]):
    /// `FAULT - LIMIT_SWITCH …`, `READY` `clear_after_s` later.
    FaultBetweenTrials { after_s: f64, clear_after_s: f64 },
    /// With the first `ACCEPTED`: `DONE <upload id + 1> <last pose>` (the guessed id of the
    /// `START` to come), and the trajectory is consumed (the `START` gets
    /// `ERR <id> NO_TRAJECTORY`).
    DoneBeforeStart,
    /// The first motion runs to its end, and its `DONE` reports this pose.
    DoneAt(BadPose),
    /// Every `START` is answered `ERR <id> BUSY` (the bridge is idle and `READY`).
    ErrBusyToStart,
    /// `HELLO` is never answered (heartbeats go on).
    NoWelcome,
    /// Every connection is closed as soon as it is accepted.
    SlamDoor,
    /// `bytes` on the wire at `at` (once); `holds`: the bridge then holds in `FAULT` (until
    /// the link drops).
    Raw { at: Trigger, bytes: Vec<u8>, holds: bool },
    /// After `ENABLED` on the first connection, nothing more is sent, heartbeats included.
    MuteAfterHandshake,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dir {
    /// Client → bridge.
    In,
    /// Bridge → client.
    Out,
}

/// One line of the wire log.
#[derive(Debug, Clone)]
struct Wire {
    /// Connection number (from 1).
    conn: u64,
    /// Wall time since the bridge started (s).
    at_s: f64,
    dir: Dir,
    /// The bridge's mode when it read the line (`In`) or sent it (`Out`).
    mode: ArmMode,
    line: String,
}

impl std::fmt::Display for Wire {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let arrow = if self.dir == Dir::In { "C→B" } else { "B→C" };
        let line: String = self.line.chars().take(120).collect();
        write!(f, "#{} {:7.3}s [{:8}] {arrow} {line}", self.conn, self.at_s, self.mode.token())
    }
}

/// What the bridge shares with the test.
#[derive(Debug, Clone, Default)]
struct Record {
    wire: Vec<Wire>,
    connections: u64,
    /// `START`s the bridge ran to their end and answered with a genuine `DONE`.
    completed: Vec<RequestId>,
}

#[derive(Debug, Clone)]
struct Upload {
    id: RequestId,
    n: u64,
    dt_s: f64,
    x_m: f64,
    samples: Vec<[f64; 4]>,
    error: Option<(ErrorCode, String)>,
}

#[derive(Debug, Clone)]
struct Run {
    id: RequestId,
    traj: Trajectory,
    started: Instant,
    next_progress: Instant,
}

impl Run {
    /// Time into the trajectory (s of trajectory time).
    fn t_s(&self, now: Instant) -> f64 {
        now.saturating_duration_since(self.started).as_secs_f64() * TIME_SCALE
    }

    /// The pose at trajectory time `t_s` (the sample reached last).
    fn pose_at(&self, t_s: f64) -> Pose {
        let n = self.traj.samples.len();
        let k = ((t_s / self.traj.dt_s).floor().max(0.0) as usize).min(n - 1);
        Pose::from_sample(&self.traj.samples[k])
    }
}

/// The bridge: arm state (kept across connections) and the current connection's state.
struct Bridge {
    m: Misbehaviour,
    limits: SafetyLimits,
    bench: Bench,
    epoch: Instant,
    rec: Arc<Mutex<Record>>,
    stop: Arc<AtomicBool>,
    mode: ArmMode,
    pose: Pose,
    accepted: Option<Trajectory>,
    run: Option<Run>,
    clears_at: Option<Instant>,
    /// The held fault survives a dropped link.
    sticky: bool,
    unsolicited_at: Option<Instant>,
    starts: u64,
    dones: u64,
    /// The one-shot misbehaviour happened.
    tricked: bool,
    conn: u64,
    greeted: bool,
    muted: bool,
    upload: Option<Upload>,
    next_hb: Instant,
    hb_seq: u64,
    out: Vec<u8>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn after(s: f64) -> Instant {
    Instant::now() + Duration::from_secs_f64(s)
}

impl Bridge {
    fn log(&self, dir: Dir, line: &str) {
        let w =
            Wire { conn: self.conn, at_s: self.epoch.elapsed().as_secs_f64(), dir, mode: self.mode, line: line.into() };
        lock(&self.rec).wire.push(w);
    }

    fn send(&mut self, msg: BridgeMsg) {
        if self.muted {
            return;
        }
        let line = msg.to_string();
        self.log(Dir::Out, &line);
        self.out.extend_from_slice(line.as_bytes());
        self.out.push(b'\n');
    }

    fn send_raw(&mut self, bytes: &[u8]) {
        if self.muted {
            return;
        }
        let head = String::from_utf8_lossy(&bytes[..bytes.len().min(48)]).escape_debug().to_string();
        self.log(Dir::Out, &format!("<{} raw bytes: {head}…>", bytes.len()));
        self.out.extend_from_slice(bytes);
    }

    fn err(&mut self, id: RequestId, code: ErrorCode, text: &str) {
        self.send(BridgeMsg::Err { id: Some(id), code, text: text.into() });
    }

    /// The arm holds with a fault: the running `START`'s id (after a last `PROGRESS`), or
    /// `-` when idle.
    fn fault(&mut self, code: FaultCode, text: &str) {
        let mut id = None;
        if let Some(run) = self.run.take() {
            let t_s = run.t_s(Instant::now());
            self.pose = run.pose_at(t_s);
            self.send(BridgeMsg::Progress { id: run.id, t_s, pose: self.pose });
            id = Some(run.id);
        }
        self.mode = ArmMode::Fault;
        self.send(BridgeMsg::Fault { id, code, text: text.into() });
    }

    fn on_line(&mut self, line: &str) {
        self.log(Dir::In, line);
        let msg = match parse_client(line) {
            Ok(m) => m,
            Err(e) => {
                if let Some(u) = &mut self.upload {
                    u.error.get_or_insert((ErrorCode::Syntax, format!("a line of the upload could not be read: {e}")));
                }
                return self.send(BridgeMsg::Err { id: request_id_hint(line), code: e.code(), text: e.to_string() });
            }
        };
        if let Some(u) = &mut self.upload
            && !matches!(
                msg,
                ClientMsg::Pt { .. } | ClientMsg::End { .. } | ClientMsg::Traj { .. } | ClientMsg::Heartbeat { .. }
            )
        {
            u.error.get_or_insert((ErrorCode::Syntax, format!("upload interrupted by {}", msg.keyword())));
        }
        if !self.greeted
            && !matches!(msg, ClientMsg::Hello { .. } | ClientMsg::EStop { .. } | ClientMsg::Heartbeat { .. })
        {
            if let Some(id) = msg.id() {
                self.err(id, ErrorCode::State, "HELLO first");
            }
            return;
        }
        match msg {
            ClientMsg::Hello { id, version } => {
                if self.m == Misbehaviour::NoWelcome {
                    return;
                }
                if version != CARTESIAN_VERSION {
                    return self.err(id, ErrorCode::Version, "protocol 1 only");
                }
                self.greeted = true;
                self.send(BridgeMsg::Welcome { id, version, text: "hostile scripted bridge".into() });
            }
            ClientMsg::Jt { id, .. } => self.err(id, ErrorCode::Syntax, "JT in protocol 1"),
            ClientMsg::Limits { id } => self.send(BridgeMsg::Limits { id, limits: self.limits.clone() }),
            ClientMsg::State { id } => self.send(BridgeMsg::State { id, mode: self.mode, pose: self.pose }),
            ClientMsg::Enable { id } => match self.mode {
                ArmMode::Disabled | ArmMode::Ready => {
                    self.mode = ArmMode::Ready;
                    self.send(BridgeMsg::Enabled { id });
                    if self.m == Misbehaviour::MuteAfterHandshake && self.conn == 1 {
                        self.muted = true;
                    }
                }
                ArmMode::Fault => self.err(id, ErrorCode::State, "holding a fault"),
                ArmMode::EStop => self.err(id, ErrorCode::EStop, "e-stop active"),
                ArmMode::Moving => self.err(id, ErrorCode::Busy, "moving"),
            },
            ClientMsg::Disable { id } => {
                if self.mode == ArmMode::Moving {
                    return self.err(id, ErrorCode::Busy, "moving");
                }
                if self.mode != ArmMode::EStop {
                    self.mode = ArmMode::Disabled;
                }
                self.accepted = None;
                self.send(BridgeMsg::Disabled { id });
            }
            ClientMsg::Traj { id, n, dt_s, x_m } => {
                if let Some(old) = self.upload.take() {
                    let text = "replaced by a new TRAJ".into();
                    self.send(BridgeMsg::Rejected { id: old.id, code: ErrorCode::Syntax, text });
                }
                self.upload = Some(Upload { id, n, dt_s, x_m, samples: Vec::new(), error: None });
            }
            ClientMsg::Pt { id, k, t_s, y_m, z_m, phi_rad } => match &mut self.upload {
                None => self.err(id, ErrorCode::Syntax, "PT outside an upload"),
                Some(u) => {
                    if u.id != id || k != u.samples.len() as u64 {
                        u.error.get_or_insert((ErrorCode::Count, format!("PT {id} {k} out of order")));
                    }
                    u.samples.push([t_s, y_m, z_m, phi_rad]);
                }
            },
            ClientMsg::End { id } => self.on_end(id),
            ClientMsg::Start { id } => self.on_start(id),
            ClientMsg::Stop { id } => {
                if let Some(run) = self.run.take() {
                    self.pose = run.pose_at(run.t_s(Instant::now()));
                    self.mode = ArmMode::Ready;
                }
                self.send(BridgeMsg::Stopped { id, pose: self.pose });
            }
            ClientMsg::EStop { id } => {
                if let Some(run) = self.run.take() {
                    self.pose = run.pose_at(run.t_s(Instant::now()));
                }
                self.mode = ArmMode::EStop;
                self.accepted = None;
                self.upload = None;
                self.send(BridgeMsg::EStop { id: Some(id) });
            }
            ClientMsg::Reset { id } => match self.mode {
                ArmMode::EStop | ArmMode::Fault => {
                    self.mode = ArmMode::Disabled;
                    self.clears_at = None;
                    self.sticky = false;
                    self.send(BridgeMsg::Released { id });
                }
                _ => self.err(id, ErrorCode::State, "nothing to reset"),
            },
            ClientMsg::Heartbeat { .. } => {}
        }
    }

    fn on_end(&mut self, id: RequestId) {
        let Some(u) = self.upload.take() else {
            return self.err(id, ErrorCode::Syntax, "END outside an upload");
        };
        if let Misbehaviour::Raw { at: Trigger::FirstEnd, bytes, .. } = &self.m
            && !self.tricked
        {
            self.tricked = true;
            let bytes = bytes.clone();
            return self.send_raw(&bytes);
        }
        let refusal = if u.id != id || u.samples.len() as u64 != u.n {
            Some((ErrorCode::Count, format!("{} of {} samples for upload {}", u.samples.len(), u.n, u.id)))
        } else if let Some(e) = u.error {
            Some(e)
        } else {
            match self.mode {
                ArmMode::Ready => None,
                ArmMode::Moving => Some((ErrorCode::Busy, "moving".into())),
                ArmMode::EStop => Some((ErrorCode::EStop, "e-stop active".into())),
                ArmMode::Disabled | ArmMode::Fault => Some((ErrorCode::State, "not ready".into())),
            }
        };
        let refusal = refusal.or_else(|| {
            (u.x_m.abs() > self.limits.start_tolerance_m).then(|| (ErrorCode::Limit, format!("x {} m", u.x_m)))
        });
        let checked = match refusal {
            Some(r) => Err(r),
            None => check(Trajectory { dt_s: u.dt_s, samples: u.samples }, &self.limits, self.pose)
                .map_err(|r| (ErrorCode::Limit, r.to_string())),
        };
        match checked {
            Err((code, text)) => self.send(BridgeMsg::Rejected { id, code, text }),
            Ok(safe) => {
                let traj = safe.trajectory().clone();
                self.bench.pour(POUR_G);
                self.send(BridgeMsg::Accepted { id });
                if self.m == Misbehaviour::DoneBeforeStart && !self.tricked {
                    self.tricked = true;
                    self.send(BridgeMsg::Done { id: RequestId(id.0 + 1), pose: safe.last_pose() });
                } else {
                    self.accepted = Some(traj);
                }
            }
        }
    }

    fn on_start(&mut self, id: RequestId) {
        if self.m == Misbehaviour::ErrBusyToStart {
            return self.err(id, ErrorCode::Busy, "a motion is running");
        }
        match self.mode {
            ArmMode::Ready => {}
            ArmMode::Moving => return self.err(id, ErrorCode::Busy, "moving"),
            ArmMode::EStop => return self.err(id, ErrorCode::EStop, "e-stop active"),
            ArmMode::Disabled | ArmMode::Fault => return self.err(id, ErrorCode::State, "not ready"),
        }
        let Some(traj) = self.accepted.take() else {
            return self.err(id, ErrorCode::NoTrajectory, "no accepted trajectory");
        };
        self.starts += 1;
        self.mode = ArmMode::Moving;
        let now = Instant::now();
        self.run = Some(Run { id, traj, started: now, next_progress: now + Duration::from_secs_f64(PROGRESS_S) });
        self.send(BridgeMsg::Started { id });
    }

    fn tick(&mut self) {
        let now = Instant::now();
        if now >= self.next_hb {
            self.send(BridgeMsg::Heartbeat { seq: self.hb_seq });
            self.hb_seq += 1;
            self.next_hb = now + Duration::from_secs_f64(HEARTBEAT_S);
        }
        if self.clears_at.is_some_and(|at| now >= at) && self.mode == ArmMode::Fault {
            self.clears_at = None;
            self.mode = ArmMode::Ready;
            self.send(BridgeMsg::Ready);
        }
        if self.unsolicited_at.is_some_and(|at| now >= at)
            && let Misbehaviour::FaultBetweenTrials { clear_after_s, .. } = self.m
        {
            self.unsolicited_at = None;
            self.fault(FaultCode::LimitSwitch, "joint 4 limit switch");
            self.clears_at = Some(after(clear_after_s));
        }
        let Some(mut run) = self.run.take() else { return };
        let t_s = run.t_s(now);
        let duration = run.traj.duration_s();
        if self.starts == 1 && !self.tricked && t_s >= duration / 2.0 {
            match self.m.clone() {
                Misbehaviour::FaultDuringStart { clear_after_s } => {
                    self.tricked = true;
                    self.run = Some(run);
                    self.fault(FaultCode::ServoAlarm, "servo amplifier alarm on joint 2");
                    self.clears_at = clear_after_s.map(after);
                    self.sticky = clear_after_s.is_none();
                    return;
                }
                Misbehaviour::Raw { at: Trigger::MidFirstMotion, bytes, holds } => {
                    self.tricked = true;
                    self.send_raw(&bytes);
                    if holds {
                        self.pose = run.pose_at(t_s);
                        self.mode = ArmMode::Fault;
                        return;
                    }
                }
                _ => {}
            }
        }
        if t_s >= duration {
            let end = run.pose_at(duration);
            self.pose = end;
            self.mode = ArmMode::Ready;
            self.dones += 1;
            match self.m.clone() {
                Misbehaviour::DoneAt(bad) if !self.tricked => {
                    self.tricked = true;
                    let pose = match bad {
                        BadPose::Absurd => Pose::new(1e308, -1e308, 1e308),
                        BadPose::Off { dy_m } => Pose::new(end.y_m + dy_m, end.z_m, end.phi_rad),
                    };
                    self.send(BridgeMsg::Done { id: run.id, pose });
                }
                _ => {
                    self.send(BridgeMsg::Done { id: run.id, pose: end });
                    lock(&self.rec).completed.push(run.id);
                }
            }
            // after a pour (not a move back to the start pose, which is short): the session
            // settles, with no robot request in flight
            if let Misbehaviour::FaultBetweenTrials { after_s, .. } = self.m
                && !self.tricked
                && duration >= POUR_MIN_S
            {
                self.tricked = true;
                self.unsolicited_at = Some(after(after_s));
            }
            return;
        }
        if now >= run.next_progress {
            self.pose = run.pose_at(t_s);
            self.send(BridgeMsg::Progress { id: run.id, t_s, pose: self.pose });
            run.next_progress = now + Duration::from_secs_f64(PROGRESS_S);
        }
        self.run = Some(run);
    }

    /// The link dropped: the arm stops where it is and goes `DISABLED` (an e-stop, and a
    /// fault that does not clear, stay); the accepted trajectory is discarded.
    fn disconnected(&mut self) {
        if let Some(run) = self.run.take() {
            self.pose = run.pose_at(run.t_s(Instant::now()));
        }
        self.accepted = None;
        self.upload = None;
        self.unsolicited_at = None;
        self.mode = match self.mode {
            ArmMode::EStop => ArmMode::EStop,
            ArmMode::Fault if self.sticky => ArmMode::Fault,
            _ => ArmMode::Disabled,
        };
        if self.mode != ArmMode::Fault {
            self.clears_at = None;
        }
    }

    fn serve(&mut self, mut stream: TcpStream) {
        self.conn += 1;
        lock(&self.rec).connections += 1;
        self.greeted = false;
        self.muted = false;
        self.upload = None;
        self.out.clear();
        self.hb_seq = 0;
        self.next_hb = Instant::now();
        if self.m == Misbehaviour::SlamDoor {
            let _ = stream.shutdown(Shutdown::Both);
            return;
        }
        let ready = stream
            .set_nonblocking(false)
            .and_then(|()| stream.set_read_timeout(Some(Duration::from_millis(5))))
            .and_then(|()| stream.set_write_timeout(Some(Duration::from_secs(2))))
            .and_then(|()| stream.set_nodelay(true));
        if ready.is_err() {
            return;
        }
        let mut lines = LineBuffer::default();
        let mut buf = [0u8; 4096];
        while !self.stop.load(Ordering::Relaxed) {
            match stream.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => lines.push(&buf[..n]),
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut | ErrorKind::Interrupted) => {}
                Err(_) => break,
            }
            while let Some(next) = lines.next_line() {
                match next {
                    Ok(line) => self.on_line(&line),
                    Err(e) => {
                        self.log(Dir::In, &format!("<unreadable: {e}>"));
                        self.send(BridgeMsg::Err { id: None, code: e.code(), text: e.to_string() });
                    }
                }
            }
            self.tick();
            if !self.out.is_empty() {
                let out = std::mem::take(&mut self.out);
                if stream.write_all(&out).and_then(|()| stream.flush()).is_err() {
                    break;
                }
            }
        }
        let _ = stream.shutdown(Shutdown::Both);
        self.disconnected();
    }
}

/// The scripted bridge on a loopback port, one connection at a time.
struct BridgeServer {
    addr: SocketAddr,
    rec: Arc<Mutex<Record>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl BridgeServer {
    fn start(m: Misbehaviour, pose: Pose, bench: Bench) -> Self {
        let listener = TcpListener::bind("127.0.0.1:0").expect("bind a loopback port");
        let addr = listener.local_addr().expect("its address");
        listener.set_nonblocking(true).expect("non-blocking accept");
        let rec = Arc::new(Mutex::new(Record::default()));
        let stop = Arc::new(AtomicBool::new(false));
        let mut bridge = Bridge {
            m,
            limits: SafetyLimits::default(),
            bench,
            epoch: Instant::now(),
            rec: rec.clone(),
            stop: stop.clone(),
            mode: ArmMode::Disabled,
            pose,
            accepted: None,
            run: None,
            clears_at: None,
            sticky: false,
            unsolicited_at: None,
            starts: 0,
            dones: 0,
            tricked: false,
            conn: 0,
            greeted: false,
            muted: false,
            upload: None,
            next_hb: Instant::now(),
            hb_seq: 0,
            out: Vec::new(),
        };
        let thread = std::thread::Builder::new()
            .name("hostile-bridge".into())
            .spawn(move || {
                while !bridge.stop.load(Ordering::Relaxed) {
                    match listener.accept() {
                        Ok((stream, _)) => bridge.serve(stream),
                        Err(_) => std::thread::sleep(Duration::from_millis(5)),
                    }
                }
            })
            .expect("bridge thread");
        BridgeServer { addr, rec, stop, thread: Some(thread) }
    }

    fn record(&self) -> Record {
        lock(&self.rec).clone()
    }
}

impl Drop for BridgeServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

// ------------------------------------------------------------------------------------
// The session, its devices and the operator
// ------------------------------------------------------------------------------------

#[derive(Debug, Clone)]
enum Entry {
    Cmd(Command),
    Ev(Event),
    Op(OperatorEvent),
}

type Log = Arc<Mutex<Vec<Entry>>>;

/// Devices that log what passes through them.
struct Logged {
    inner: HardwareDevices,
    log: Log,
}

impl Devices for Logged {
    fn connect(&mut self, now_s: f64) {
        self.inner.connect(now_s);
    }
    fn execute(&mut self, command: &Command, now_s: f64) {
        lock(&self.log).push(Entry::Cmd(command.clone()));
        self.inner.execute(command, now_s);
    }
    fn poll_event(&mut self, now_s: f64) -> Option<Event> {
        let e = self.inner.poll_event(now_s)?;
        lock(&self.log).push(Entry::Ev(e.clone()));
        Some(e)
    }
    fn next_event_s(&self) -> Option<f64> {
        self.inner.next_event_s()
    }
    fn describe(&self) -> String {
        self.inner.describe()
    }
}

/// One epoch of the robot session, headless (auto-prepare, auto-accept, two automatic
/// retries of retryable faults), its device timeouts scaled to mean lab wall time.
fn session_config() -> SessionConfig {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/sim-robot.ron"))
        .expect("sessions/sim-robot.ron");
    let mut cfg: SessionConfig = ron::from_str(&text).expect("the shipped session config parses");
    cfg.schedule.epochs = 1;
    cfg.policy = Policy::headless();
    let t = &mut cfg.timeouts;
    for x in [&mut t.tare_s, &mut t.upload_s, &mut t.motion_margin_s, &mut t.reading_s, &mut t.stop_s] {
        *x *= TIME_SCALE;
    }
    // 10 s of wall time for the arm to be back after a fault, a reset or a reconnect
    t.arm_ready_s = 100.0;
    cfg
}

/// The default hardware config with driver timeouts that a loaded machine does not trip.
fn hardware() -> HardwareConfig {
    let mut hw = HardwareConfig::default();
    hw.scale.stable_timeout_s = 5.0;
    hw.robot.watchdog_s = 2.0;
    hw
}

/// A hardware config for the cases without a working link: short connect deadline.
fn hardware_unreachable() -> HardwareConfig {
    let mut hw = hardware();
    hw.robot.connect_timeout_s = 1.0;
    hw.robot.connect_deadline_s = 2.0;
    hw.robot.reply_timeout_s = 0.5;
    hw.robot.reconnect_interval_s = 0.2;
    hw
}

struct Scenario {
    /// `None`: nothing listens on the bridge's port.
    bridge: Option<Misbehaviour>,
    hw: HardwareConfig,
    cfg: SessionConfig,
    /// Abort once this many trials are recorded.
    trials: usize,
    /// Fault prompts the operator answers with "retry the trial" before it aborts at one.
    retries: u32,
}

impl Scenario {
    fn new(bridge: Misbehaviour) -> Self {
        Scenario { bridge: Some(bridge), hw: hardware(), cfg: session_config(), trials: 2, retries: 0 }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum End {
    /// The wanted number of trials was recorded; the operator aborted.
    Trials,
    /// A fault prompt waited for a person; the operator aborted.
    Fault(Prompt),
}

struct Outcome {
    session: Session,
    end: End,
    /// Every prompt the operator saw, in order.
    prompts: Vec<Prompt>,
    devlog: Vec<Entry>,
    rec: Record,
    files: Vec<SessionFile>,
    /// The session's log lines, from the last view.
    log: Vec<String>,
}

fn fault_prompt(p: &Prompt) -> Option<(FaultKind, &str)> {
    match &p.kind {
        PromptKind::Fault { kind, message, .. } => Some((*kind, message.as_str())),
        _ => None,
    }
}

fn wire_text(wire: &[Wire], range: std::ops::Range<usize>) -> String {
    let r = range.start.min(wire.len())..range.end.min(wire.len());
    wire[r].iter().map(|w| format!("  {w}\n")).collect()
}

/// Runs a session against the scenario's bridge and a well-behaved scale until the
/// operator aborts it (after the wanted trials, or at a fault prompt once its retries are
/// used up); panics with the wire and the session's log if that takes longer than
/// [`DEADLINE`].
fn run(scn: Scenario) -> Outcome {
    let t0 = Instant::now();
    let start = {
        let s = scn.cfg.schedule.task.start;
        Pose::new(s[0], s[1], s[2])
    };
    let bench = Bench::default();
    let spec = FaultSpec::parse("noise-g:2", SCALE_FAULTS).expect("scale faults");
    let scale =
        serve_scale_tcp(ScaleSim::new(bench.clone(), spec, 7, TIME_SCALE).expect("scale simulator"), "127.0.0.1:0")
            .expect("scale server");
    let scale_url = format!("tcp://{}", scale.addr().expect("a TCP scale"));
    let (bridge, robot_url) = match scn.bridge.clone() {
        Some(m) => {
            let b = BridgeServer::start(m, start, bench.clone());
            let url = format!("tcp://{}", b.addr);
            (Some(b), url)
        }
        None => {
            // a port that was bound, then closed: nothing listens there
            let l = TcpListener::bind("127.0.0.1:0").expect("bind");
            let addr = l.local_addr().expect("address");
            drop(l);
            (None, format!("tcp://{addr}"))
        }
    };
    let log: Log = Arc::default();
    let devices = Logged {
        inner: HardwareDevices::new(&scale_url, &robot_url, scn.hw.clone()).expect("device URLs"),
        log: log.clone(),
    };
    let storage = MemoryStorage::default();
    let h = runner::spawn(
        Session::new(scn.cfg.clone()).expect("session config"),
        Box::new(devices),
        Box::new(storage.clone()),
        RunnerOptions { pace: Pace::RealTime { speed: TIME_SCALE }, start: true },
    )
    .expect("runner");

    let mut rev = 0;
    let mut prompts: Vec<Prompt> = Vec::new();
    let mut seen_at: Option<(u64, Instant)> = None;
    let mut answered: Vec<u64> = Vec::new();
    let mut retries = scn.retries;
    let mut end = None;
    let mut last_log: Vec<String> = Vec::new();
    let mut timed_out = false;
    while !h.is_done() {
        if t0.elapsed() > DEADLINE {
            timed_out = true;
            break;
        }
        let Some(s) = h.wait_newer(rev, Duration::from_millis(100)) else { continue };
        rev = s.revision;
        last_log = s.view.log.iter().map(|l| format!("{:8.2} {}", l.at_s, l.text)).collect();
        if end.is_some() {
            continue;
        }
        if s.view.progress.trials_done >= scn.trials {
            end = Some(End::Trials);
            lock(&log).push(Entry::Op(OperatorEvent::Abort));
            h.send(OperatorEvent::Abort);
            continue;
        }
        let Some(p) = s.view.prompt.clone() else { continue };
        if !prompts.iter().any(|q| q.id == p.id) {
            prompts.push(p.clone());
        }
        if answered.contains(&p.id.0) {
            continue;
        }
        let event = match &p.kind {
            PromptKind::Fault { .. } => {
                let since = match seen_at {
                    Some((id, at)) if id == p.id.0 => at,
                    _ => {
                        seen_at = Some((p.id.0, Instant::now()));
                        continue;
                    }
                };
                if since.elapsed() < PROMPT_SETTLE {
                    continue;
                }
                if retries > 0 && s.view.actions.contains(&Action::RetryTrial) {
                    retries -= 1;
                    p.answer(Answer::RetryTrial)
                } else {
                    end = Some(End::Fault(p.clone()));
                    OperatorEvent::Abort
                }
            }
            PromptKind::PrepareTrial { .. } => p.answer(Answer::BottleRefilled),
            PromptKind::DecideReading { .. } | PromptKind::ConfirmReading { .. } => p.answer(Answer::RejectReading),
        };
        answered.push(p.id.0);
        lock(&log).push(Entry::Op(event.clone()));
        h.send(event);
    }
    let rec = bridge.as_ref().map(BridgeServer::record).unwrap_or_default();
    if timed_out {
        let _ = h.shutdown();
        let n = rec.wire.len();
        panic!(
            "no end within {DEADLINE:?} (ended by: {end:?})\nlast wire lines:\n{}session log:\n  {}",
            wire_text(&rec.wire, n.saturating_sub(40)..n),
            last_log.join("\n  ")
        );
    }
    let session = h.join().expect("the runner ends");
    drop(bridge);
    scale.stop();
    let files = lock(&storage.files).clone();
    let devlog = lock(&log).clone();
    eprintln!("run took {:.1} s of wall time", t0.elapsed().as_secs_f64());
    let end = end.expect("the operator aborted the session (or the runner ended on its own)");
    assert_eq!(session.state(), State::Aborted, "the operator's abort ended the run");
    Outcome { session, end, prompts, devlog, rec, files, log: last_log }
}

// ------------------------------------------------------------------------------------
// The checks
// ------------------------------------------------------------------------------------

impl Outcome {
    fn wire(&self) -> &[Wire] {
        &self.rec.wire
    }

    fn context(&self) -> String {
        let n = self.wire().len();
        let k = self.devlog.len();
        let devlog: String = self.devlog[k.saturating_sub(25)..]
            .iter()
            .map(|e| {
                let line = match e {
                    Entry::Cmd(c) => format!("cmd {c:?}"),
                    Entry::Ev(ev) => format!("ev  {ev:?}"),
                    Entry::Op(op) => format!("op  {op:?}"),
                };
                format!("  {}\n", line.chars().take(160).collect::<String>())
            })
            .collect();
        // the upload's samples and the heartbeats left out
        let wire: Vec<&Wire> =
            self.wire().iter().filter(|w| !w.line.starts_with("PT ") && !w.line.starts_with("HB ")).collect();
        let m = wire.len();
        let shown: String = wire[m.saturating_sub(60)..].iter().map(|w| format!("  {w}\n")).collect();
        format!(
            "end: {:?}\nwire (last 60 of {m} lines that are not PT or HB, {n} in all):\n{shown}devices (last 25 of \
             {k}):\n{devlog}session log:\n  {}",
            self.end,
            self.log.join("\n  ")
        )
    }

    /// Indices of the wire lines in direction `dir` that start with `prefix`.
    fn find(&self, dir: Dir, prefix: &str) -> Vec<usize> {
        self.wire()
            .iter()
            .enumerate()
            .filter(|(_, w)| w.dir == dir && w.line.starts_with(prefix))
            .map(|(i, _)| i)
            .collect()
    }

    /// (a) No `TRAJ` or `START` reached the bridge while its mode was not `READY`.
    fn no_motion_to_a_bridge_that_is_not_ready(&self) {
        for (i, w) in self.wire().iter().enumerate() {
            let motion = w.line.starts_with("TRAJ ") || w.line.starts_with("START ");
            if w.dir == Dir::In && motion && w.mode != ArmMode::Ready {
                panic!(
                    "`{}` reached the bridge in mode {}:\n{}",
                    w.line,
                    w.mode.token(),
                    wire_text(self.wire(), i.saturating_sub(12)..i + 3)
                );
            }
        }
    }

    /// (b) Every accepted trial's last `START` got `STARTED` and a genuine `DONE` on the
    /// wire, in that order.
    fn accepted_trials_were_observed(&self) {
        for t in self.session.trials().iter().filter(|t| t.status == TrialStatus::Accepted) {
            let start = self.devlog.iter().rev().find_map(|e| match e {
                Entry::Cmd(Command::Robot(RobotCommand::Start { id, motion: Motion::Trial(i) })) if *i == t.index => {
                    Some(*id)
                }
                _ => None,
            });
            let Some(id) = start else {
                panic!("trial {} is accepted but the session never started its motion\n{}", t.index, self.context());
            };
            let started = self.find(Dir::Out, &format!("STARTED {}", id.0));
            let done = self.find(Dir::Out, &format!("DONE {} ", id.0));
            assert!(
                started.len() == 1 && done.len() == 1 && started[0] < done[0],
                "trial {} is accepted: its START {} needs one STARTED and then one DONE on the wire\n{}",
                t.index,
                id.0,
                self.context()
            );
            assert!(
                self.rec.completed.contains(&id),
                "trial {} is accepted but the bridge did not run START {} to its end\n{}",
                t.index,
                id.0,
                self.context()
            );
        }
    }

    /// Every fault in the session's record, and in the last saved file.
    fn faults(&self) -> (Vec<FaultRecord>, Vec<FaultRecord>) {
        let s = &self.session;
        let mut mem: Vec<FaultRecord> = s.session_faults().to_vec();
        for t in s.trials().iter().chain(s.interrupted()).chain(s.current()) {
            mem.extend(t.faults.iter().cloned());
        }
        let mut file = Vec::new();
        if let Some(f) = self.files.last() {
            file.extend(f.record.session_faults.iter().cloned());
            for t in f.record.trials.iter().chain(&f.record.interrupted) {
                file.extend(t.faults.iter().cloned());
            }
        }
        (mem, file)
    }

    /// (c) A fault of `kind` whose message names `text` is in the record and in the file.
    fn recorded(&self, kind: FaultKind, text: &str) {
        let (mem, file) = self.faults();
        let hit = |v: &[FaultRecord]| v.iter().any(|f| f.kind == kind && f.message.contains(text));
        assert!(hit(&mem), "no {kind} fault naming `{text}` in the session's record: {mem:#?}\n{}", self.context());
        assert!(hit(&file), "no {kind} fault naming `{text}` in the last saved file: {file:#?}\n{}", self.context());
    }

    /// (c) The lost link's typed cause (its [`LinkCause::word`]) is in the record and the file.
    fn lost_with(&self, word: &str) {
        let (mem, file) = self.faults();
        let hit = |v: &[FaultRecord]| {
            v.iter()
                .any(|f| f.kind == FaultKind::RobotDisconnected && f.cause.as_ref().is_some_and(|c| c.word() == word))
        };
        assert!(hit(&mem), "no lost link caused by {word} in the session's record: {mem:#?}\n{}", self.context());
        assert!(hit(&file), "no lost link caused by {word} in the last saved file: {file:#?}\n{}", self.context());
    }

    /// (c) The operator got a fault prompt of one of `kinds` whose message names `text`.
    fn prompted(&self, kinds: &[FaultKind], text: &str) {
        let ok = self.prompts.iter().filter_map(fault_prompt).any(|(k, m)| kinds.contains(&k) && m.contains(text));
        assert!(ok, "no {kinds:?} prompt naming `{text}`: {:#?}\n{}", self.prompts, self.context());
    }

    /// (d) The run ended at a fault prompt of `kind` (returned).
    fn ended_at_fault(&self, kind: FaultKind) -> &Prompt {
        match &self.end {
            End::Fault(p) if fault_prompt(p).is_some_and(|(k, _)| k == kind) => p,
            other => {
                panic!("expected the run to wait for a person at a {kind} prompt, got {other:?}\n{}", self.context())
            }
        }
    }

    /// (d) The run reached its trials, `accepted` of them accepted.
    fn ended_with_trials(&self, accepted: usize) {
        assert_eq!(self.end, End::Trials, "{}", self.context());
        let n = self.session.trials().iter().filter(|t| t.status == TrialStatus::Accepted).count();
        assert!(n >= accepted, "{n} trials accepted, expected {accepted}\n{}", self.context());
    }

    /// The checks every run passes: (a) and (b).
    fn common(&self) {
        self.no_motion_to_a_bridge_that_is_not_ready();
        self.accepted_trials_were_observed();
    }

    /// The first index after `from` of a line in `dir` starting with `prefix`.
    fn next(&self, from: usize, dir: Dir, prefix: &str) -> Option<usize> {
        self.find(dir, prefix).into_iter().find(|i| *i > from)
    }
}

// ------------------------------------------------------------------------------------
// The tests
// ------------------------------------------------------------------------------------

/// The control: the scripted bridge without misbehaviour runs two trials to acceptance
/// (so check (b) is not vacuous in the other tests).
#[test]
fn a_correct_scripted_bridge_runs_trials_to_acceptance() {
    let o = run(Scenario::new(Misbehaviour::None));
    o.common();
    o.ended_with_trials(2);
    assert!(o.prompts.iter().all(|p| fault_prompt(p).is_none()), "{:#?}", o.prompts);
    let (faults, _) = o.faults();
    assert!(faults.is_empty(), "{faults:#?}");
    assert!(!o.find(Dir::Out, "ENABLED ").is_empty(), "the client enabled the DISABLED bridge");
}

/// Case 1: `FAULT <start id> SERVO_ALARM` halfway through the first motion, never cleared:
/// the session stops, retries (policy), waits for `READY` up to `arm_ready_s`, then asks a
/// person (`ArmNotReady`, naming the held robot fault). Nothing is uploaded or started
/// after the fault.
#[test]
fn servo_alarm_that_never_clears_waits_for_a_person() {
    let mut scn = Scenario::new(Misbehaviour::FaultDuringStart { clear_after_s: None });
    scn.cfg.timeouts.arm_ready_s = 20.0; // 2 s of wall time
    let o = run(scn);
    o.common();
    let p = o.ended_at_fault(FaultKind::ArmNotReady);
    let (_, msg) = fault_prompt(p).unwrap_or((FaultKind::ArmNotReady, ""));
    assert!(msg.contains("robot fault"), "the prompt names the held fault: {msg}");
    o.prompted(&[FaultKind::ArmNotReady], "did not become ready");
    o.recorded(FaultKind::RobotFault, "SERVO_ALARM");
    let fault = o.find(Dir::Out, "FAULT ");
    assert_eq!(fault.len(), 1, "{}", o.context());
    let starts = o.find(Dir::In, "START ");
    assert_eq!(starts.len(), 1, "one START, the one that faulted\n{}", o.context());
    let start_id = o.wire()[starts[0]].line.trim_start_matches("START ").to_string();
    assert!(o.wire()[fault[0]].line.starts_with(&format!("FAULT {start_id} SERVO_ALARM")), "{}", o.context());
    assert_eq!(o.next(fault[0], Dir::In, "TRAJ "), None, "no upload after the fault\n{}", o.context());
    assert!(o.session.trials().is_empty(), "no trial recorded: {:#?}", o.session.trials());
}

/// Case 2: The same fault, cleared 0.3 s later by an unsolicited `READY`: the policy retries
/// the trial once the arm is back (the first upload after the fault comes after the
/// `READY`), the fault stays in the trial's record, and the session goes on.
#[test]
fn servo_alarm_cleared_by_ready_is_retried_and_recorded() {
    let o = run(Scenario::new(Misbehaviour::FaultDuringStart { clear_after_s: Some(0.3) }));
    o.common();
    o.ended_with_trials(2);
    let fault = o.find(Dir::Out, "FAULT ");
    assert_eq!(fault.len(), 1, "{}", o.context());
    let ready = o.next(fault[0], Dir::Out, "READY").expect("the bridge cleared its fault");
    let traj = o.next(fault[0], Dir::In, "TRAJ ").expect("an upload after the fault");
    assert!(traj > ready, "the next upload waited for READY\n{}", o.context());
    o.recorded(FaultKind::RobotFault, "SERVO_ALARM");
    let t0 = &o.session.trials()[0];
    assert!(t0.faults.iter().any(|f| f.message.contains("SERVO_ALARM")), "{:#?}", t0.faults);
    assert!(
        t0.decisions.iter().any(|d| d.decision == Decision::RetryTrial && d.by == DecidedBy::Policy),
        "the headless policy retried: {:#?}",
        t0.decisions
    );
}

/// Case 3: An unsolicited `FAULT - LIMIT_SWITCH` shortly after the first `DONE` (the trial
/// settling, no robot request in flight), cleared 0.5 s later: recorded with the trial,
/// nothing moves until `READY`, and the session goes on.
#[test]
fn unsolicited_limit_switch_after_a_done_is_recorded_and_waits_for_ready() {
    let o = run(Scenario::new(Misbehaviour::FaultBetweenTrials { after_s: 0.05, clear_after_s: 0.5 }));
    o.common();
    o.ended_with_trials(2);
    let fault = o.find(Dir::Out, "FAULT - LIMIT_SWITCH");
    assert_eq!(fault.len(), 1, "{}", o.context());
    let ready = o.next(fault[0], Dir::Out, "READY").expect("the bridge cleared its fault");
    let traj = o.next(fault[0], Dir::In, "TRAJ ").expect("an upload after the fault");
    assert!(traj > ready, "the next upload waited for READY\n{}", o.context());
    o.recorded(FaultKind::RobotFault, "LIMIT_SWITCH");
}

/// Case 4: `DONE <start id>` before the `START` was even sent (the bridge guessed the id), then
/// `ERR <id> NO_TRAJECTORY` to the `START`: a `BadReport` for a person, no trial.
#[test]
fn done_before_start_is_a_bad_report_and_counts_for_nothing() {
    let o = run(Scenario::new(Misbehaviour::DoneBeforeStart));
    o.common();
    o.ended_at_fault(FaultKind::BadReport);
    o.prompted(&[FaultKind::BadReport], "before STARTED");
    o.recorded(FaultKind::BadReport, "before STARTED");
    let start = o.find(Dir::In, "START ");
    assert_eq!(start.len(), 1, "{}", o.context());
    let id = o.wire()[start[0]].line.trim_start_matches("START ").to_string();
    let early = o.find(Dir::Out, &format!("DONE {id} "));
    assert!(early.len() == 1 && early[0] < start[0], "the DONE came first\n{}", o.context());
    assert!(o.next(start[0], Dir::Out, &format!("ERR {id} NO_TRAJECTORY")).is_some(), "{}", o.context());
    assert!(o.session.trials().is_empty(), "{:#?}", o.session.trials());
}

/// Case 5a: `DONE` at `1e308 -1e308 1e308` (finite, so it parses): a `BadReport`, no trial.
#[test]
fn done_at_an_absurd_pose_is_a_bad_report() {
    let o = run(Scenario::new(Misbehaviour::DoneAt(BadPose::Absurd)));
    o.common();
    o.ended_at_fault(FaultKind::BadReport);
    assert!(!o.find(Dir::Out, "DONE ").is_empty() && o.wire().iter().any(|w| w.line.contains("1e308")));
    o.prompted(&[FaultKind::BadReport], "outside the workspace");
    o.recorded(FaultKind::BadReport, "outside the workspace");
    assert!(o.session.trials().is_empty(), "{:#?}", o.session.trials());
}

/// Case 5b: `DONE` 5 cm off the trajectory's last sample (inside the workspace): a
/// `BadReport`, no trial.
#[test]
fn done_five_cm_off_the_trajectory_end_is_a_bad_report() {
    let o = run(Scenario::new(Misbehaviour::DoneAt(BadPose::Off { dy_m: 0.05 })));
    o.common();
    o.ended_at_fault(FaultKind::BadReport);
    o.prompted(&[FaultKind::BadReport], "last sample");
    o.recorded(FaultKind::BadReport, "last sample");
    assert!(o.session.trials().is_empty(), "{:#?}", o.session.trials());
}

/// Case 6: `ERR <start id> BUSY` to every `START` (from an idle, `READY` bridge): a robot fault
/// each time, retried twice by the policy, then a person decides. Before each retried
/// upload the client asked the bridge's mode again (`STATE`).
#[test]
fn err_busy_to_the_start_in_flight_is_retried_then_waits_for_a_person() {
    let o = run(Scenario::new(Misbehaviour::ErrBusyToStart));
    o.common();
    o.ended_at_fault(FaultKind::RobotFault);
    o.prompted(&[FaultKind::RobotFault], "BUSY");
    o.recorded(FaultKind::RobotFault, "BUSY");
    let starts = o.find(Dir::In, "START ");
    assert_eq!(starts.len(), 3, "the first START and two automatic retries\n{}", o.context());
    for s in &starts {
        let id = o.wire()[*s].line.trim_start_matches("START ").to_string();
        let err = o.next(*s, Dir::Out, &format!("ERR {id} BUSY")).expect("refused");
        if let Some(traj) = o.next(err, Dir::In, "TRAJ ") {
            let state = o.next(err, Dir::In, "STATE ");
            assert!(state.is_some_and(|st| st < traj), "a STATE before the next upload\n{}", o.context());
        }
    }
    assert!(o.session.trials().is_empty(), "{:#?}", o.session.trials());
}

/// Case 7a: A bridge that never answers `HELLO` (but sends heartbeats): after
/// `connect_deadline_s` the session is told why, and a person decides.
#[test]
fn a_bridge_that_never_welcomes_is_reported_with_the_cause() {
    let mut scn = Scenario::new(Misbehaviour::NoWelcome);
    scn.hw = hardware_unreachable();
    scn.cfg.timeouts.arm_ready_s = 600.0;
    let o = run(scn);
    o.common();
    o.ended_at_fault(FaultKind::RobotDisconnected);
    o.prompted(&[FaultKind::RobotDisconnected], "did not answer HELLO");
    o.recorded(FaultKind::RobotDisconnected, "did not answer HELLO");
    assert!(o.rec.connections >= 2, "the client tried again: {} connection(s)", o.rec.connections);
    assert!(
        o.wire().iter().filter(|w| w.dir == Dir::In).all(|w| w.line.starts_with("HELLO ") || w.line.starts_with("HB "))
    );
}

/// Case 7a': The same with a connect deadline shorter than the reply timeout (a valid config:
/// deadline 1.5 s ≥ connect timeout 1 s; reply timeout 2 s): the report still names the
/// unanswered `HELLO`, not "no connection attempt finished".
#[test]
fn a_bridge_that_never_welcomes_is_named_even_before_the_hello_times_out() {
    let mut scn = Scenario::new(Misbehaviour::NoWelcome);
    scn.hw = hardware_unreachable();
    scn.hw.robot.reply_timeout_s = 2.0;
    scn.hw.robot.connect_deadline_s = 1.5;
    scn.cfg.timeouts.arm_ready_s = 600.0;
    let o = run(scn);
    o.common();
    o.ended_at_fault(FaultKind::RobotDisconnected);
    o.prompted(&[FaultKind::RobotDisconnected], "HELLO");
    o.recorded(FaultKind::RobotDisconnected, "HELLO");
}

/// Case 7b: Nothing listening (a port that was bound, then closed): the session is told why
/// after `connect_deadline_s`.
#[test]
fn nothing_listening_is_reported_with_the_cause() {
    let mut scn = Scenario::new(Misbehaviour::None);
    scn.bridge = None;
    scn.hw = hardware_unreachable();
    scn.cfg.timeouts.arm_ready_s = 600.0;
    let o = run(scn);
    o.common();
    o.ended_at_fault(FaultKind::RobotDisconnected);
    o.prompted(&[FaultKind::RobotDisconnected], "cannot connect");
    o.recorded(FaultKind::RobotDisconnected, "cannot connect");
}

/// Case 7c: A reconnect storm: every connection is closed as soon as it is accepted. The
/// session is told, with the cause, once, and a person decides.
#[test]
fn a_reconnect_storm_is_reported_with_the_cause() {
    let mut scn = Scenario::new(Misbehaviour::SlamDoor);
    scn.hw = hardware_unreachable();
    scn.hw.robot.reconnect_interval_s = 0.05;
    scn.cfg.timeouts.arm_ready_s = 600.0;
    let o = run(scn);
    o.common();
    o.ended_at_fault(FaultKind::RobotDisconnected);
    o.prompted(&[FaultKind::RobotDisconnected], "connection lost");
    o.recorded(FaultKind::RobotDisconnected, "connection lost");
    assert!(o.rec.connections >= 5, "a storm: {} connection(s)", o.rec.connections);
    let outage = o.prompts.iter().filter_map(fault_prompt).filter(|(k, _)| *k == FaultKind::RobotDisconnected).count();
    assert_eq!(outage, 1, "the outage is reported once: {:#?}", o.prompts);
}

/// A run where the bridge breaks the link once with `bytes` (at `at`, holding in `FAULT`
/// if `holds`), then behaves. With `auto_retry` the headless policy retries the robot
/// fault the client reports before it drops the link; without, every fault waits for the
/// operator. The operator retries the trial once the link is lost; the run ends after one
/// recorded trial.
fn link_breaker(at: Trigger, bytes: &[u8], holds: bool, auto_retry: bool) -> Outcome {
    let mut scn = Scenario::new(Misbehaviour::Raw { at, bytes: bytes.to_vec(), holds });
    if !auto_retry {
        scn.cfg.policy.auto_retry_faults = 0;
    }
    scn.retries = 2;
    scn.trials = 1;
    run(scn)
}

/// What every link-breaking run shows: (a), (b), the client's fault naming `cause` in the
/// record, the lost link's prompt naming it too, a reconnect, and the trial done after
/// the operator's retry.
fn link_broken_and_recovered(o: &Outcome, (client_text, cause): (&str, &str)) {
    o.common();
    o.ended_with_trials(1);
    o.recorded(FaultKind::RobotFault, client_text);
    o.lost_with(cause);
    o.prompted(&[FaultKind::RobotDisconnected], cause);
    assert!(o.rec.connections >= 2, "the client reconnected\n{}", o.context());
}

/// The client's words for a megabyte line, and the lost link's typed cause.
const MEGABYTE_CAUSE: (&str, &str) = ("longer than the maximum", "overlong line");
const NON_UTF8: &[u8] = b"PROGRESS 7 0.1 -0.2\xff\xfe 0.0 0.0\n";
const NON_UTF8_CAUSE: (&str, &str) = ("not printable", "not text");
const MELTDOWN: &[u8] = b"FAULT - MELTDOWN core\n";

fn megabyte() -> Vec<u8> {
    vec![b'A'; 1 << 20]
}

/// Case 8a: A 1 MB line without a newline instead of `ACCEPTED`, headless policy: the client
/// drops the link (overlong); the cause must be in the record and in the prompt for the
/// lost link; after the operator's retry the bridge (now correct) gets the trial done.
#[test]
fn a_megabyte_line_breaks_the_link_and_the_prompt_names_it() {
    let o = link_breaker(Trigger::FirstEnd, &megabyte(), false, true);
    link_broken_and_recovered(&o, MEGABYTE_CAUSE);
}

/// Case 8a': The same with every fault left to the operator: the prompt names the cause.
#[test]
fn a_megabyte_line_breaks_the_link_and_the_prompt_names_it_without_auto_retry() {
    let o = link_breaker(Trigger::FirstEnd, &megabyte(), false, false);
    link_broken_and_recovered(&o, MEGABYTE_CAUSE);
}

/// Case 8b: A line with bytes that are not UTF-8 in the middle of a motion, headless policy:
/// the link is dropped; the cause must be recorded and shown; the retry recovers.
#[test]
fn a_non_utf8_line_breaks_the_link_and_the_prompt_names_it() {
    let o = link_breaker(Trigger::MidFirstMotion, NON_UTF8, false, true);
    link_broken_and_recovered(&o, NON_UTF8_CAUSE);
}

/// Case 8b': The same with every fault left to the operator.
#[test]
fn a_non_utf8_line_breaks_the_link_and_the_prompt_names_it_without_auto_retry() {
    let o = link_breaker(Trigger::MidFirstMotion, NON_UTF8, false, false);
    link_broken_and_recovered(&o, NON_UTF8_CAUSE);
}

/// Case 8c: After the handshake the bridge sends nothing, heartbeats included: the client's
/// watchdog drops the link, the cause is recorded and shown; the retry recovers.
#[test]
fn silence_after_the_handshake_trips_the_watchdog_and_the_retry_recovers() {
    let mut scn = Scenario::new(Misbehaviour::MuteAfterHandshake);
    scn.retries = 1;
    scn.trials = 1;
    let o = run(scn);
    o.common();
    o.ended_with_trials(1);
    o.recorded(FaultKind::Watchdog, "silent");
    o.lost_with("silence");
    o.prompted(&[FaultKind::Watchdog, FaultKind::RobotDisconnected], "silence");
}

/// Case 8d: `FAULT - MELTDOWN core` (a code the protocol does not have) halfway through a
/// motion, the bridge holding, headless policy: a malformed line, the link is dropped, the
/// line must be in the record and the prompt; the retry recovers.
#[test]
fn an_unknown_fault_code_breaks_the_link_and_the_prompt_names_it() {
    let o = link_breaker(Trigger::MidFirstMotion, MELTDOWN, true, true);
    link_broken_and_recovered(&o, ("MELTDOWN", "unknown fault code"));
}

/// Case 8d': The same with every fault left to the operator.
#[test]
fn an_unknown_fault_code_breaks_the_link_and_the_prompt_names_it_without_auto_retry() {
    let o = link_breaker(Trigger::MidFirstMotion, MELTDOWN, true, false);
    link_broken_and_recovered(&o, ("MELTDOWN", "unknown fault code"));
}
