//! A simulated PA-10 bridge that speaks the bridge protocol (`hardware/PROTOCOL.md`) on
//! loopback TCP, backed by the pouring model, with fault injection.
//!
//! [`BridgeSim`] is the bridge as a sans-IO state machine (lines and wall-clock seconds
//! in, lines out); [`serve_bridge_tcp`] runs it on a TCP port for one client at a time.
//! The simulated arm:
//!
//! * starts `DISABLED` at the given pose; `ENABLE` makes it `READY`;
//! * validates every upload itself (the third check, after the session's gate and the
//!   client's): the sample count and indices, finite values, `t = k·dt_s` from 0 and
//!   strictly increasing, its own [`SafetyLimits`], the first sample at its current pose,
//!   `x_m` in its plane — then answers `ACCEPTED` or `REJECTED <code>`;
//! * executes the accepted trajectory on `START` in real time divided by `time_scale`
//!   (sample `k` is reached at `k·dt_s / time_scale` of wall time), reporting `PROGRESS`
//!   at `progress-hz` and `DONE` with the last sample's pose;
//! * pours: at `START` it runs [`pourlab::pouring::simulate_into`] over the trajectory and,
//!   as execution passes step `k`, adds `trace.target[k] · fill_g` grams to the shared
//!   [`Bench`], so the scale simulator weighs what the pour put in the glass. A motion
//!   stopped midway has poured only its steps so far. Every motion starts with a full
//!   bottle (the operator refills it before every trial; what a move back to the start
//!   pose pours lands in the glass before the next tare empties it);
//! * on `STOP`, a fault, an e-stop, the watchdog or a dropped connection holds where it
//!   is; after a fault or an e-stop it first sends a `PROGRESS` with the pose where it
//!   holds. An e-stop refuses motion until `RESET`; a dropped connection leaves it
//!   `DISABLED` (or in e-stop). Its state persists across connections: the arm does not
//!   jump.
//!
//! Faults ([`BRIDGE_FAULTS`], grammar of [`crate::faults`]): `estop`, `servo-alarm`,
//! `limit-switch`, `deadman`, `tracking-error`, `watchdog` (the bridge goes silent for
//! `silence-s`) and `disconnect` strike halfway through a trajectory (opportunity: each
//! `START`); `disconnect-upload` closes the connection after half of an upload's samples
//! (opportunity: each `TRAJ`); `delay` (by `delay-s`), `duplicate` (sent twice) and
//! `wrong-id` (id + 1) act on replies to the session's commands — `ACCEPTED`, `REJECTED`,
//! `STARTED`, `DONE`, `STOPPED`, `RELEASED` (opportunity: each such reply, in order; the
//! handshake's replies are never touched); `nan` writes `NaN` for `y` in a `PROGRESS`
//! (opportunity: each `PROGRESS`). Settings: `delay-s` (0.3), `progress-hz` (10),
//! `watchdog-s` (0.5: the bridge's own watchdog on the client), `silence-s` (2),
//! `heartbeat-s` (0.1). Link timings are wall-clock seconds, unscaled.
//!
//! ## What this module does not do
//!
//! No inverse kinematics, joint limits, dynamics or interpolation between samples: the
//! pose jumps from sample to sample. No reordering of lines (a delayed reply delays what
//! follows it). It is a test and demo device, not a model of a real controller's timing.

use std::collections::{BTreeMap, VecDeque};
use std::io::{Read, Write};
use std::net::{Shutdown, SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pourlab::pouring::{self, PourGeometry, PourTrace};
use pourlab::session::protocol::RequestId;
use pourlab::session::safety::{Pose, SafetyLimits, Trajectory, ViolationKind, check, check_with_joints};

use crate::bench::Bench;
use crate::bridge::{
    ArmMode, BridgeMsg, CARTESIAN_VERSION, ClientMsg, ErrorCode, FaultCode, Joints, LineBuffer, MAX_LINE_BYTES,
    PROTOCOL_VERSION, parse_client, request_id_hint,
};
use crate::faults::{FaultPlan, FaultSpec, Known};

/// The faults and settings the bridge simulator knows.
pub const BRIDGE_FAULTS: &[Known] = &[
    Known::Fault("estop"),
    Known::Fault("servo-alarm"),
    Known::Fault("limit-switch"),
    Known::Fault("deadman"),
    Known::Fault("tracking-error"),
    Known::Fault("watchdog"),
    Known::Fault("disconnect-upload"),
    Known::Fault("disconnect"),
    Known::Fault("delay"),
    Known::Fault("duplicate"),
    Known::Fault("wrong-id"),
    Known::Fault("nan"),
    Known::Setting("delay-s"),
    Known::Setting("progress-hz"),
    Known::Setting("watchdog-s"),
    Known::Setting("silence-s"),
    Known::Setting("heartbeat-s"),
];

/// What the bridge says it is in `WELCOME`.
pub const SIM_BRIDGE_TEXT: &str = "pourlab simulated PA-10 bridge";

/// How long a simulated arm fault holds before `READY` (s of wall time).
const FAULT_CLEAR_S: f64 = 0.2;

/// A fault that strikes halfway through a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
enum MidFault {
    EStop,
    Arm(FaultCode, &'static str),
    Silence,
    Disconnect,
}

/// An upload being received.
#[derive(Debug, Clone)]
struct Upload {
    id: RequestId,
    n: u64,
    dt_s: f64,
    x_m: f64,
    samples: Vec<[f64; 4]>,
    /// The `JT` lines (version 2), one after each `PT`.
    joints: Vec<Joints>,
    received: u64,
    error: Option<(ErrorCode, String)>,
    cut_after: Option<u64>,
}

/// A motion being executed.
#[derive(Debug, Clone)]
struct Run {
    id: RequestId,
    traj: Trajectory,
    /// The joint path to execute (version 2): the pose is its forward kinematics.
    joints: Option<Vec<Joints>>,
    started_s: f64,
    poured_steps: usize,
    next_progress_s: f64,
    fault: Option<(f64, MidFault)>,
}

/// The simulated bridge (sans-IO): feed it the connection's lifecycle, the client's
/// bytes and the wall clock; take the lines to send.
#[derive(Debug, Clone)]
pub struct BridgeSim {
    bench: Bench,
    geometry: PourGeometry,
    fill_g: f64,
    limits: SafetyLimits,
    plan: FaultPlan,
    time_scale: f64,
    plane_x_m: f64,
    delay_s: f64,
    progress_hz: f64,
    watchdog_s: f64,
    silence_s: f64,
    heartbeat_s: f64,
    pose: Pose,
    mode: ArmMode,
    /// The arm's joints (rad), when the limits have an arm model.
    joints: Option<Joints>,
    accepted: Option<(RequestId, Trajectory, Option<Vec<Joints>>)>,
    upload: Option<Upload>,
    running: Option<Run>,
    trace: PourTrace,
    fault_clears_s: Option<f64>,
    silent_until_s: Option<f64>,
    // per connection
    connected: bool,
    greeted: bool,
    /// The protocol version of this connection's `HELLO`.
    version: u32,
    lines: LineBuffer,
    outbox: VecDeque<(f64, String)>,
    last_due_s: f64,
    last_rx_s: f64,
    next_hb_s: f64,
    hb_seq: u64,
    close: Option<String>,
    stats: SimStats,
}

/// Counters of the simulator.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimStats {
    /// Clients that have connected since the simulator was made, one at a time.
    pub connections: u64,
    /// Uploads that passed validation at their `END` and were answered `ACCEPTED`.
    pub accepted: u64,
    /// Uploads answered `REJECTED`: failed at their `END`, or cut short by a new `TRAJ`.
    pub rejected: u64,
    /// Trajectories run to the end.
    pub done: u64,
    /// Lines from the client that could not be read.
    pub bad_lines: u64,
    /// Grams poured into the glass in total.
    pub poured_g: f64,
    /// Times the bridge's watchdog stopped the arm.
    pub watchdog_trips: u64,
}

impl BridgeSim {
    /// A bridge whose arm stands at `start`, `DISABLED`, enforcing `limits`, pouring with
    /// `geometry` a bottle of `fill_g` grams into `bench`, injecting `faults` with draws
    /// from `seed`, executing trajectories `time_scale` times faster than real time (1 for
    /// real time; > 1 for tests). Check it with [`Self::validate`].
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        bench: Bench,
        geometry: PourGeometry,
        fill_g: f64,
        start: Pose,
        limits: SafetyLimits,
        faults: FaultSpec,
        seed: u64,
        time_scale: f64,
    ) -> Self {
        let plan = FaultPlan::new(faults, seed);
        // the arm's joints at the start pose: the model's solution from its home posture
        let joints = limits
            .arm
            .as_deref()
            .map(|arm| arm.solve(&arm.target(start.y_m, start.z_m, start.phi_rad), &arm.home_rad()).joints);
        Self {
            bench,
            geometry,
            fill_g,
            limits,
            time_scale,
            plane_x_m: 0.0,
            delay_s: plan.setting("delay-s", 0.3),
            progress_hz: plan.setting("progress-hz", 10.0),
            watchdog_s: plan.setting("watchdog-s", 0.5),
            silence_s: plan.setting("silence-s", 2.0),
            heartbeat_s: plan.setting("heartbeat-s", 0.1),
            plan,
            pose: start,
            mode: ArmMode::Disabled,
            joints,
            accepted: None,
            upload: None,
            running: None,
            trace: PourTrace::default(),
            fault_clears_s: None,
            silent_until_s: None,
            connected: false,
            greeted: false,
            version: CARTESIAN_VERSION,
            lines: LineBuffer::new(MAX_LINE_BYTES),
            outbox: VecDeque::new(),
            last_due_s: 0.0,
            last_rx_s: 0.0,
            next_hb_s: 0.0,
            hb_seq: 0,
            close: None,
            stats: SimStats::default(),
        }
    }

    /// The same bridge with its wrist plane at `x_m` (default 0): uploads must carry it.
    pub fn with_plane_x_m(mut self, x_m: f64) -> Self {
        self.plane_x_m = x_m;
        self
    }

    /// Checks the arguments: finite `time_scale` > 0, finite `fill_g` > 0, a finite
    /// start pose, valid limits and geometry, settings > 0.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |name: &str, x: f64| {
            if x.is_finite() && x > 0.0 { Ok(()) } else { Err(format!("bridge simulator: {name} = {x}: expected > 0")) }
        };
        positive("time_scale", self.time_scale)?;
        positive("fill_g", self.fill_g)?;
        positive("progress-hz", self.progress_hz)?;
        positive("watchdog-s", self.watchdog_s)?;
        positive("silence-s", self.silence_s)?;
        positive("heartbeat-s", self.heartbeat_s)?;
        if !(self.delay_s.is_finite() && self.delay_s >= 0.0) {
            return Err(format!("bridge simulator: delay-s = {}: expected >= 0", self.delay_s));
        }
        if !self.pose.is_finite() || !self.plane_x_m.is_finite() {
            return Err("bridge simulator: the start pose and the plane must be finite".into());
        }
        self.limits.validate().map_err(|e| format!("bridge simulator: {e}"))?;
        self.geometry.validate().map_err(|e| format!("bridge simulator: {e}"))?;
        Ok(())
    }

    /// Where the arm is (or was when its motion last moved a sample).
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The arm's mode as the bridge reports it; `DISABLED` until a client sends `ENABLE`.
    pub fn mode(&self) -> ArmMode {
        self.mode
    }

    /// How often each fault fired.
    pub fn fired(&self) -> &BTreeMap<String, u64> {
        self.plan.fired()
    }

    /// Connection, upload, line, pour and watchdog counters since the simulator was made.
    pub fn stats(&self) -> &SimStats {
        &self.stats
    }

    /// True while a client is connected.
    pub fn is_connected(&self) -> bool {
        self.connected
    }

    // ---------------------------------------------------------------- connection lifecycle

    /// A client connected at `now_s`.
    pub fn client_connected(&mut self, now_s: f64) {
        self.connected = true;
        self.greeted = false;
        self.lines = LineBuffer::new(MAX_LINE_BYTES);
        self.outbox.clear();
        self.last_due_s = now_s;
        self.last_rx_s = now_s;
        self.next_hb_s = now_s;
        self.close = None;
        self.upload = None;
        self.silent_until_s = None;
        self.stats.connections += 1;
    }

    /// The client's connection ended at `now_s`: the arm stops where it is and the drives
    /// go off (an e-stop stays).
    pub fn client_disconnected(&mut self, now_s: f64) {
        self.halt(now_s);
        if self.mode != ArmMode::EStop {
            self.mode = ArmMode::Disabled;
        }
        self.fault_clears_s = None;
        self.silent_until_s = None;
        self.accepted = None;
        self.upload = None;
        self.connected = false;
        self.outbox.clear();
    }

    /// Once, when the bridge wants the connection closed (watchdog, injected disconnect):
    /// why.
    pub fn poll_close(&mut self) -> Option<String> {
        self.close.take()
    }

    /// The next line due at `now_s` (without terminator).
    pub fn poll_transmit(&mut self, now_s: f64) -> Option<String> {
        match self.outbox.front() {
            Some((due, _)) if *due <= now_s => self.outbox.pop_front().map(|(_, l)| l),
            _ => None,
        }
    }

    fn push(&mut self, line: String, due_s: f64) {
        if self.silent_until_s.is_some() || !self.connected {
            return;
        }
        let due = due_s.max(self.last_due_s);
        self.last_due_s = due;
        self.outbox.push_back((due, line));
    }

    fn send(&mut self, msg: BridgeMsg, now_s: f64) {
        self.push(msg.to_string(), now_s);
    }

    /// A reply to one of the session's commands: subject to `wrong-id`, `delay` and
    /// `duplicate`.
    fn reply(&mut self, msg: BridgeMsg, now_s: f64) {
        let msg = if self.plan.fires("wrong-id") {
            match msg.id() {
                Some(id) => msg.with_id(RequestId(id.0.wrapping_add(1))),
                None => msg,
            }
        } else {
            msg
        };
        let due = if self.plan.fires("delay") { now_s + self.delay_s } else { now_s };
        let twice = self.plan.fires("duplicate");
        let line = msg.to_string();
        if twice {
            self.push(line.clone(), due);
        }
        self.push(line, due);
    }

    // ---------------------------------------------------------------- input

    /// Bytes from the client at `now_s`.
    pub fn receive(&mut self, bytes: &[u8], now_s: f64) {
        self.lines.push(bytes);
        while let Some(next) = self.lines.next_line() {
            match next {
                Ok(line) => self.line_in(&line, now_s),
                Err(e) => {
                    self.last_rx_s = now_s;
                    self.bad_line(None, e.code(), e.to_string(), now_s);
                }
            }
            if self.close.is_some() {
                break;
            }
        }
    }

    /// One line from the client at `now_s`.
    pub fn line_in(&mut self, line: &str, now_s: f64) {
        self.last_rx_s = now_s;
        match parse_client(line) {
            Ok(msg) => self.handle(msg, now_s),
            Err(e) => self.bad_line(request_id_hint(line), e.code(), e.to_string(), now_s),
        }
    }

    fn bad_line(&mut self, id: Option<RequestId>, code: ErrorCode, text: String, now_s: f64) {
        self.stats.bad_lines += 1;
        if let Some(u) = &mut self.upload
            && u.error.is_none()
        {
            u.error = Some((ErrorCode::Syntax, format!("a line inside the upload could not be read: {text}")));
        }
        self.send(BridgeMsg::Err { id, code, text }, now_s);
    }

    fn handle(&mut self, msg: ClientMsg, now_s: f64) {
        match (&msg, &mut self.upload) {
            (ClientMsg::Pt { .. } | ClientMsg::Jt { .. } | ClientMsg::End { .. } | ClientMsg::Heartbeat { .. }, _)
            | (_, None) => {}
            // A new upload replaces an unfinished one, which is answered now.
            (ClientMsg::Traj { .. }, Some(_)) => {
                if let Some(u) = self.upload.take() {
                    let text = "upload interrupted by TRAJ (a new upload)".into();
                    self.stats.rejected += 1;
                    self.reply(BridgeMsg::Rejected { id: u.id, code: ErrorCode::Syntax, text }, now_s);
                }
            }
            // Anything else makes it fail; it is answered at its END.
            (other, Some(u)) => {
                if u.error.is_none() {
                    u.error = Some(match other {
                        ClientMsg::EStop { .. } => (ErrorCode::EStop, "e-stop during the upload".into()),
                        _ => (ErrorCode::Syntax, format!("upload interrupted by {}", other.keyword())),
                    });
                }
            }
        }
        match msg {
            ClientMsg::Heartbeat { .. } => {}
            ClientMsg::EStop { id } => self.estop(Some(id), now_s),
            ClientMsg::Hello { id, version } => {
                // version 2 (joints) needs the arm model to execute them
                let speaks = version == CARTESIAN_VERSION || (version == PROTOCOL_VERSION && self.limits.arm.is_some());
                if speaks {
                    self.greeted = true;
                    self.version = version;
                    // the simulator declares its time scale, so that a session at another pace
                    // is refused at connect
                    let text = format!("{SIM_BRIDGE_TEXT} time-scale={}", self.time_scale);
                    self.send(BridgeMsg::Welcome { id, version, text }, now_s);
                } else {
                    let top = if self.limits.arm.is_some() { PROTOCOL_VERSION } else { CARTESIAN_VERSION };
                    let text = format!("this bridge speaks protocol versions 1 to {top}, not {version}");
                    self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::Version, text }, now_s);
                }
            }
            other if !self.greeted => {
                let text = format!("{} before HELLO", other.keyword());
                self.send(BridgeMsg::Err { id: other.id(), code: ErrorCode::State, text }, now_s);
            }
            ClientMsg::Limits { id } => self.send(BridgeMsg::Limits { id, limits: self.limits.clone() }, now_s),
            ClientMsg::State { id } => {
                let (mode, pose) = (self.mode, self.pose);
                self.send(BridgeMsg::State { id, mode, pose }, now_s);
                self.report_joints(Some(id), now_s);
            }
            ClientMsg::Enable { id } => {
                let refusal = match self.mode {
                    ArmMode::Disabled | ArmMode::Ready | ArmMode::Moving => None,
                    ArmMode::Fault => Some((ErrorCode::State, "holding after a fault (READY follows when it clears)")),
                    ArmMode::EStop => Some((ErrorCode::EStop, "e-stop active: RESET first")),
                };
                match refusal {
                    None => {
                        if self.mode == ArmMode::Disabled {
                            self.mode = ArmMode::Ready;
                        }
                        self.send(BridgeMsg::Enabled { id }, now_s);
                    }
                    Some((code, text)) => self.send(BridgeMsg::Err { id: Some(id), code, text: text.into() }, now_s),
                }
            }
            ClientMsg::Disable { id } => match self.mode {
                ArmMode::Moving => {
                    let text = "a motion is running: STOP first".into();
                    self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::Busy, text }, now_s);
                }
                ArmMode::EStop => {
                    let text = "e-stop active: RESET first".into();
                    self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::EStop, text }, now_s);
                }
                ArmMode::Disabled | ArmMode::Ready | ArmMode::Fault => {
                    self.mode = ArmMode::Disabled;
                    self.fault_clears_s = None;
                    self.accepted = None;
                    self.send(BridgeMsg::Disabled { id }, now_s);
                }
            },
            ClientMsg::Traj { id, n, dt_s, x_m } => {
                let error = (n > self.limits.max_samples as u64).then(|| {
                    (
                        ErrorCode::TooLong,
                        format!("{n} samples, more than this bridge's maximum {}", self.limits.max_samples),
                    )
                });
                let cut_after = self.plan.fires("disconnect-upload").then_some((n / 2).max(1));
                let samples = if error.is_none() { Vec::with_capacity(n as usize) } else { Vec::new() };
                let joints = Vec::new();
                self.upload = Some(Upload { id, n, dt_s, x_m, samples, joints, received: 0, error, cut_after });
            }
            ClientMsg::Pt { id, k, t_s, y_m, z_m, phi_rad } => self.point(id, k, [t_s, y_m, z_m, phi_rad], now_s),
            ClientMsg::Jt { id, k, joints_rad } => self.joint_point(id, k, joints_rad, now_s),
            ClientMsg::End { id } => self.end(id, now_s),
            ClientMsg::Start { id } => self.start(id, now_s),
            ClientMsg::Stop { id } => {
                self.halt(now_s);
                if self.mode == ArmMode::Moving {
                    self.mode = ArmMode::Ready;
                }
                let pose = self.pose;
                self.reply(BridgeMsg::Stopped { id, pose }, now_s);
                self.report_joints(Some(id), now_s);
            }
            ClientMsg::Reset { id } => match self.mode {
                ArmMode::EStop | ArmMode::Fault => {
                    self.mode = ArmMode::Disabled;
                    self.fault_clears_s = None;
                    self.reply(BridgeMsg::Released { id }, now_s);
                }
                ArmMode::Disabled | ArmMode::Ready | ArmMode::Moving => {
                    let text = "nothing to reset (no e-stop, no fault)".into();
                    self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::State, text }, now_s);
                }
            },
        }
    }

    fn point(&mut self, id: RequestId, k: u64, sample: [f64; 4], now_s: f64) {
        let Some(u) = &mut self.upload else {
            let text = "PT outside an upload (TRAJ first)".into();
            return self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::Syntax, text }, now_s);
        };
        if u.error.is_none() {
            if id != u.id {
                u.error = Some((ErrorCode::Count, format!("PT of request {} inside upload {}", id.0, u.id.0)));
            } else if k != u.received {
                u.error = Some((ErrorCode::Count, format!("PT index {k} where {} was expected", u.received)));
            } else if u.received >= u.n {
                u.error = Some((ErrorCode::Count, format!("more than the {} samples TRAJ announced", u.n)));
            } else {
                u.samples.push(sample);
            }
        }
        u.received += 1;
        if u.cut_after.is_some_and(|c| u.received >= c) {
            self.close = Some("simulated disconnect inside an upload".into());
        }
    }

    /// A `JT` line (version 2): the joints of the sample whose `PT` came just before.
    fn joint_point(&mut self, id: RequestId, k: u64, joints: Joints, now_s: f64) {
        let Some(u) = &mut self.upload else {
            let text = "JT outside an upload (TRAJ first)".into();
            return self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::Syntax, text }, now_s);
        };
        if u.error.is_none() {
            if self.version < PROTOCOL_VERSION {
                u.error = Some((ErrorCode::Syntax, "JT in a protocol 1 conversation".into()));
            } else if id != u.id {
                u.error = Some((ErrorCode::Count, format!("JT of request {} inside upload {}", id.0, u.id.0)));
            } else if u.joints.len() as u64 != k || u.samples.len() != u.joints.len() + 1 {
                u.error = Some((ErrorCode::Count, format!("JT {k} not right after PT {k}")));
            } else {
                u.joints.push(joints);
            }
        }
    }

    /// `JOINTS` after a report (version 2, with an arm model).
    fn report_joints(&mut self, id: Option<RequestId>, now_s: f64) {
        if let (true, Some(joints_rad)) = (self.version >= PROTOCOL_VERSION, self.joints) {
            self.send(BridgeMsg::Joints { id, joints_rad }, now_s);
        }
    }

    fn end(&mut self, id: RequestId, now_s: f64) {
        let Some(u) = self.upload.take() else {
            let text = "END outside an upload (TRAJ first)".into();
            return self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::Syntax, text }, now_s);
        };
        if u.cut_after.is_some() {
            self.close = Some("simulated disconnect inside an upload".into());
            return;
        }
        match self.validate_upload(&u, id) {
            Ok(traj) => {
                self.stats.accepted += 1;
                let joints = (self.version >= PROTOCOL_VERSION).then_some(u.joints);
                self.accepted = Some((u.id, traj, joints));
                self.reply(BridgeMsg::Accepted { id: u.id }, now_s);
            }
            Err((code, text)) => {
                self.stats.rejected += 1;
                self.reply(BridgeMsg::Rejected { id: u.id, code, text }, now_s);
            }
        }
    }

    /// The third check: the upload as a trajectory, or why not.
    fn validate_upload(&self, u: &Upload, end_id: RequestId) -> Result<Trajectory, (ErrorCode, String)> {
        if let Some(e) = &u.error {
            return Err(e.clone());
        }
        if end_id != u.id {
            return Err((ErrorCode::Count, format!("END of request {} inside upload {}", end_id.0, u.id.0)));
        }
        if u.received != u.n {
            return Err((ErrorCode::Count, format!("TRAJ announced {} samples, {} came", u.n, u.received)));
        }
        self.may_move()?;
        let off_plane_m = (u.x_m - self.plane_x_m).abs();
        if off_plane_m.is_nan() || off_plane_m > self.limits.start_tolerance_m {
            return Err((
                ErrorCode::Limit,
                format!("x_m = {} is not this bridge's wrist plane x = {} m", u.x_m, self.plane_x_m),
            ));
        }
        let traj = Trajectory { dt_s: u.dt_s, samples: u.samples.clone() };
        let checked = if self.version >= PROTOCOL_VERSION {
            if u.joints.len() as u64 != u.n {
                return Err((ErrorCode::Count, format!("{} PT lines but {} JT lines", u.n, u.joints.len())));
            }
            // the joints must start where the arm's are
            if let (Some(now), Some(first)) = (self.joints, u.joints.first()) {
                let tolerance = self.limits.start_tolerance_rad;
                if let Some((j, off)) = pourlab::kinematics::first_joint_apart(first, &now, tolerance) {
                    return Err((
                        ErrorCode::StartPose,
                        format!(
                            "joint {} of the first sample is {off:.4} rad from the arm's (tolerance {tolerance} rad)",
                            pourlab::kinematics::JOINT_NAMES[j]
                        ),
                    ));
                }
            }
            check_with_joints(traj, &self.limits, self.pose, &u.joints)
        } else {
            check(traj, &self.limits, self.pose)
        };
        match checked {
            Ok(safe) => Ok(safe.trajectory().clone()),
            Err(refusal) => {
                let code = refusal.violations.first().map_or(ErrorCode::Limit, |v| violation_code(&v.kind));
                let list: Vec<String> = refusal.violations.iter().map(ToString::to_string).collect();
                Err((code, list.join("; ")))
            }
        }
    }

    /// Whether the mode allows motion.
    fn may_move(&self) -> Result<(), (ErrorCode, String)> {
        match self.mode {
            ArmMode::Ready => Ok(()),
            ArmMode::Moving => Err((ErrorCode::Busy, "a motion is running".into())),
            ArmMode::Disabled => Err((ErrorCode::State, "drives disabled: ENABLE first".into())),
            ArmMode::Fault => Err((ErrorCode::State, "holding after a fault (READY follows when it clears)".into())),
            ArmMode::EStop => Err((ErrorCode::EStop, "e-stop active: RESET first".into())),
        }
    }

    fn start(&mut self, id: RequestId, now_s: f64) {
        if let Err((code, text)) = self.may_move() {
            return self.send(BridgeMsg::Err { id: Some(id), code, text }, now_s);
        }
        let Some((_, traj, joints)) = self.accepted.take() else {
            let text = "no accepted trajectory".into();
            return self.send(BridgeMsg::Err { id: Some(id), code: ErrorCode::NoTrajectory, text }, now_s);
        };
        let col = |i: usize| -> Vec<f64> { traj.samples.iter().map(|s| s[i]).collect() };
        if let Err(e) = pouring::simulate_into(&self.geometry, &col(1), &col(2), &col(3), traj.dt_s, &mut self.trace) {
            let text = format!("pouring model: {e}");
            return self.send(BridgeMsg::Fault { id: Some(id), code: FaultCode::Controller, text }, now_s);
        }
        let mut fault = None;
        for (name, what) in [
            ("estop", MidFault::EStop),
            ("servo-alarm", MidFault::Arm(FaultCode::ServoAlarm, "servo alarm on J5 (simulated)")),
            ("limit-switch", MidFault::Arm(FaultCode::LimitSwitch, "limit switch of J3 (simulated)")),
            ("deadman", MidFault::Arm(FaultCode::Deadman, "deadman switch released (simulated)")),
            ("tracking-error", MidFault::Arm(FaultCode::TrackingError, "tracking error beyond 5 mm (simulated)")),
            ("watchdog", MidFault::Silence),
            ("disconnect", MidFault::Disconnect),
        ] {
            // Every fault gets its opportunity at every START; the first that fires strikes.
            if self.plan.fires(name) && fault.is_none() {
                fault = Some((traj.duration_s() / 2.0, what));
            }
        }
        self.running = Some(Run {
            id,
            traj,
            joints,
            started_s: now_s,
            poured_steps: 0,
            next_progress_s: now_s + 1.0 / self.progress_hz,
            fault,
        });
        self.mode = ArmMode::Moving;
        self.reply(BridgeMsg::Started { id }, now_s);
    }

    fn estop(&mut self, id: Option<RequestId>, now_s: f64) {
        self.halt(now_s);
        self.mode = ArmMode::EStop;
        self.fault_clears_s = None;
        self.accepted = None;
        self.send(BridgeMsg::EStop { id }, now_s);
    }

    // ---------------------------------------------------------------- motion

    /// Trajectory time of the running motion at wall time `now_s`.
    fn traj_time(&self, run: &Run, now_s: f64) -> f64 {
        ((now_s - run.started_s) * self.time_scale).max(0.0)
    }

    /// Moves the running motion to trajectory time `t_s`: pours through the step reached
    /// and takes its pose.
    fn advance_to(&mut self, t_s: f64) {
        let Some(run) = &mut self.running else { return };
        let n = run.traj.samples.len();
        if n == 0 {
            return;
        }
        let k = ((t_s / run.traj.dt_s).floor().max(0.0) as usize).min(n - 1);
        if k + 1 > run.poured_steps {
            let grams: f64 = self.trace.target.get(run.poured_steps..=k).map_or(0.0, |s| s.iter().sum()) * self.fill_g;
            self.bench.pour(grams);
            if grams.is_finite() && grams > 0.0 {
                self.stats.poured_g += grams;
            }
            run.poured_steps = k + 1;
        }
        match (run.joints.as_ref().and_then(|j| j.get(k)), self.limits.arm.as_deref()) {
            // executing joints: the pose is where they put the neck
            (Some(q), Some(arm)) => {
                let ([y, z, phi], _, _) = arm.task_pose(&arm.neck(q));
                self.pose = Pose::new(y, z, phi);
                self.joints = Some(*q);
            }
            _ => {
                self.pose = Pose::from_sample(&run.traj.samples[k]);
                // a Cartesian motion: the bridge's own inverse kinematics, warm-started
                if let (Some(arm), Some(q)) = (self.limits.arm.as_deref(), self.joints) {
                    self.joints =
                        Some(arm.solve(&arm.target(self.pose.y_m, self.pose.z_m, self.pose.phi_rad), &q).joints);
                }
            }
        }
    }

    /// Stops the running motion where it is at `now_s`.
    fn halt(&mut self, now_s: f64) {
        if let Some(run) = &self.running {
            let t = self.traj_time(run, now_s).min(run.traj.duration_s());
            self.advance_to(t);
        }
        self.running = None;
    }

    /// Lets wall time pass to `now_s`: motion, progress, injected faults, heartbeats, the
    /// watchdog on the client.
    pub fn handle_timeout(&mut self, now_s: f64) {
        if let Some(until) = self.silent_until_s
            && now_s >= until
        {
            self.silent_until_s = None;
            if self.mode == ArmMode::Fault {
                self.mode = ArmMode::Ready;
                self.send(BridgeMsg::Ready, now_s);
            }
        }
        if let Some(at) = self.fault_clears_s
            && now_s >= at
        {
            self.fault_clears_s = None;
            if self.mode == ArmMode::Fault {
                self.mode = ArmMode::Ready;
                self.send(BridgeMsg::Ready, now_s);
            }
        }
        if !self.connected {
            return;
        }
        let silent_s = now_s - self.last_rx_s;
        if silent_s > self.watchdog_s {
            let id = self.running.as_ref().map(|r| r.id);
            self.halt(now_s);
            if self.mode != ArmMode::EStop {
                self.mode = ArmMode::Disabled;
            }
            self.stats.watchdog_trips += 1;
            let text = format!("client silent for {silent_s:.2} s (watchdog {} s): arm stopped", self.watchdog_s);
            self.send(BridgeMsg::Fault { id, code: FaultCode::Watchdog, text }, now_s);
            self.close = Some("watchdog: client silent".into());
            return;
        }
        if now_s >= self.next_hb_s {
            let seq = self.hb_seq;
            self.hb_seq = self.hb_seq.wrapping_add(1);
            self.send(BridgeMsg::Heartbeat { seq }, now_s);
            self.next_hb_s += self.heartbeat_s;
            if self.next_hb_s <= now_s {
                self.next_hb_s = now_s + self.heartbeat_s;
            }
        }
        self.step_motion(now_s);
    }

    fn step_motion(&mut self, now_s: f64) {
        let Some(run) = &self.running else { return };
        let (id, duration_s) = (run.id, run.traj.duration_s());
        let t = self.traj_time(run, now_s);
        if let Some((at_s, fault)) = run.fault
            && t >= at_s
        {
            return self.strike(id, at_s, fault, now_s);
        }
        if t >= duration_s {
            self.advance_to(duration_s);
            self.running = None;
            self.mode = ArmMode::Ready;
            self.stats.done += 1;
            let pose = self.pose;
            self.reply(BridgeMsg::Done { id, pose }, now_s);
            return self.report_joints(Some(id), now_s);
        }
        self.advance_to(t);
        let due = self.running.as_ref().is_some_and(|r| now_s >= r.next_progress_s);
        if due {
            if let Some(r) = &mut self.running {
                r.next_progress_s += 1.0 / self.progress_hz;
                if r.next_progress_s <= now_s {
                    r.next_progress_s = now_s + 1.0 / self.progress_hz;
                }
            }
            let mut pose = self.pose;
            if self.plan.fires("nan") {
                pose.y_m = f64::NAN;
            }
            self.send(BridgeMsg::Progress { id, t_s: t, pose }, now_s);
            self.report_joints(Some(id), now_s);
        }
    }

    /// A fault halfway through the motion `id`, at trajectory time `at_s`.
    fn strike(&mut self, id: RequestId, at_s: f64, fault: MidFault, now_s: f64) {
        self.advance_to(at_s);
        self.running = None;
        let pose = self.pose;
        match fault {
            MidFault::EStop => {
                self.send(BridgeMsg::Progress { id, t_s: at_s, pose }, now_s);
                self.report_joints(Some(id), now_s);
                self.mode = ArmMode::EStop;
                self.accepted = None;
                self.send(BridgeMsg::EStop { id: None }, now_s);
            }
            MidFault::Arm(code, text) => {
                self.send(BridgeMsg::Progress { id, t_s: at_s, pose }, now_s);
                self.report_joints(Some(id), now_s);
                self.mode = ArmMode::Fault;
                self.fault_clears_s = Some(now_s + FAULT_CLEAR_S);
                self.send(BridgeMsg::Fault { id: Some(id), code, text: text.into() }, now_s);
            }
            MidFault::Silence => {
                self.mode = ArmMode::Fault;
                self.outbox.clear();
                self.silent_until_s = Some(now_s + self.silence_s);
            }
            MidFault::Disconnect => {
                self.close = Some("simulated disconnect mid-trajectory".into());
            }
        }
    }
}

/// The error code of a gate violation.
fn violation_code(kind: &ViolationKind) -> ErrorCode {
    match kind {
        ViolationKind::InvalidLimits { .. }
        | ViolationKind::OutOfWorkspace { .. }
        | ViolationKind::TooFast { .. }
        | ViolationKind::TooAbrupt { .. }
        | ViolationKind::Unreachable { .. }
        | ViolationKind::JointOutOfRange { .. }
        | ViolationKind::JointTooFast { .. }
        | ViolationKind::JointTooAbrupt { .. }
        | ViolationKind::NearSingular { .. } => ErrorCode::Limit,
        ViolationKind::JointCount { .. } => ErrorCode::Count,
        ViolationKind::BadSampleSpacing { .. }
        | ViolationKind::StartTimeNotZero
        | ViolationKind::TimeNotIncreasing
        | ViolationKind::TimeOffGrid { .. } => ErrorCode::TimeOrder,
        ViolationKind::Empty => ErrorCode::Empty,
        ViolationKind::TooManySamples { .. } | ViolationKind::TooLong { .. } => ErrorCode::TooLong,
        ViolationKind::NonFinite => ErrorCode::NonFinite,
        ViolationKind::StartPoseMismatch { .. } => ErrorCode::StartPose,
    }
}

// ------------------------------------------------------------------------------------
// TCP server
// ------------------------------------------------------------------------------------

/// What a running simulator looks like from outside (for tests and the hardware panel).
#[derive(Debug, Clone, PartialEq)]
pub struct SimStatus {
    /// The arm's mode as the bridge reports it (`DISABLED` until a client's `ENABLE`).
    pub mode: ArmMode,
    /// Where the arm is, or was when its motion last moved a sample.
    pub pose: Pose,
    /// True while a client is connected.
    pub client_connected: bool,
    /// How often each fault fired.
    pub fired: BTreeMap<String, u64>,
    /// The simulator's [`SimStats`] counters when this status was taken.
    pub stats: SimStats,
}

impl SimStatus {
    fn of(sim: &BridgeSim) -> Self {
        Self {
            mode: sim.mode,
            pose: sim.pose,
            client_connected: sim.connected,
            fired: sim.fired().clone(),
            stats: sim.stats.clone(),
        }
    }
}

/// A [`BridgeSim`] serving TCP on its own thread; stopped by [`Self::stop`] or on drop.
pub struct BridgeSimServer {
    addr: SocketAddr,
    stop: Arc<AtomicBool>,
    status: Arc<Mutex<SimStatus>>,
    thread: Option<JoinHandle<()>>,
}

impl BridgeSimServer {
    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// The simulator's state now.
    pub fn status(&self) -> SimStatus {
        match self.status.lock() {
            Ok(s) => s.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    /// Stops serving (the client's connection is closed, the arm stops) and joins the
    /// thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for BridgeSimServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// How long the server sleeps between looks at the socket (s).
const POLL_S: f64 = 0.002;

/// Serves `sim` on `addr` (`"127.0.0.1:0"` for any free port), one client at a time; the
/// next client is served after the previous one disconnected. Fails if the simulator's
/// arguments are invalid ([`BridgeSim::validate`]) or the address cannot be bound.
pub fn serve_bridge_tcp(sim: BridgeSim, addr: &str) -> std::io::Result<BridgeSimServer> {
    sim.validate().map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidInput, e))?;
    let listener = TcpListener::bind(addr)?;
    listener.set_nonblocking(true)?;
    let local = listener.local_addr()?;
    let stop = Arc::new(AtomicBool::new(false));
    let status = Arc::new(Mutex::new(SimStatus::of(&sim)));
    let thread = {
        let (stop, status) = (stop.clone(), status.clone());
        std::thread::Builder::new().name("sim-bridge".into()).spawn(move || serve(sim, listener, &stop, &status))?
    };
    Ok(BridgeSimServer { addr: local, stop, status, thread: Some(thread) })
}

fn publish(sim: &BridgeSim, status: &Mutex<SimStatus>) {
    let s = SimStatus::of(sim);
    match status.lock() {
        Ok(mut g) => *g = s,
        Err(p) => *p.into_inner() = s,
    }
}

fn serve(mut sim: BridgeSim, listener: TcpListener, stop: &AtomicBool, status: &Mutex<SimStatus>) {
    let epoch = Instant::now();
    let now = || epoch.elapsed().as_secs_f64();
    while !stop.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                serve_one(&mut sim, stream, stop, status, &now);
            }
            Err(_) => {
                // No client (or a failed accept): time still passes for faults to clear.
                sim.handle_timeout(now());
                std::thread::sleep(Duration::from_secs_f64(POLL_S));
            }
        }
        publish(&sim, status);
    }
}

fn serve_one(
    sim: &mut BridgeSim,
    mut stream: TcpStream,
    stop: &AtomicBool,
    status: &Mutex<SimStatus>,
    now: &dyn Fn() -> f64,
) {
    let setup = stream
        .set_nonblocking(false)
        .and_then(|()| stream.set_read_timeout(Some(Duration::from_secs_f64(POLL_S))))
        .and_then(|()| stream.set_write_timeout(Some(Duration::from_secs(1))))
        .and_then(|()| stream.set_nodelay(true));
    if setup.is_err() {
        let _ = stream.shutdown(Shutdown::Both);
        return;
    }
    sim.client_connected(now());
    let mut buf = [0u8; 4096];
    'conn: while !stop.load(Ordering::SeqCst) {
        match stream.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => sim.receive(&buf[..n], now()),
            Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => {}
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(_) => break,
        }
        let t = now();
        sim.handle_timeout(t);
        let mut out = Vec::new();
        while let Some(line) = sim.poll_transmit(t) {
            out.extend_from_slice(line.as_bytes());
            out.push(b'\n');
        }
        if !out.is_empty() && stream.write_all(&out).is_err() {
            break 'conn;
        }
        if sim.poll_close().is_some() {
            break;
        }
        publish(sim, status);
    }
    let _ = stream.shutdown(Shutdown::Both);
    sim.client_disconnected(now());
    publish(sim, status);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bridge::{encode_upload, parse_bridge};
    use pourlab::session::safety::{check, min_jerk_move};

    const START: Pose = Pose::new(-0.34, 0.0, 0.3);

    fn sim(faults: &str) -> BridgeSim {
        let spec = FaultSpec::parse(faults, BRIDGE_FAULTS).unwrap();
        BridgeSim::new(Bench::new(150.0), PourGeometry::default(), 250.0, START, SafetyLimits::default(), spec, 1, 1.0)
    }

    /// Feeds lines at `t` and returns everything due then (heartbeats left out).
    fn talk(s: &mut BridgeSim, lines: &[String], t: f64) -> Vec<BridgeMsg> {
        for l in lines {
            s.line_in(l, t);
        }
        s.handle_timeout(t);
        let mut out = Vec::new();
        while let Some(l) = s.poll_transmit(t) {
            let m = parse_bridge(&l).unwrap_or_else(|e| panic!("{l}: {e}"));
            if !matches!(m, BridgeMsg::Heartbeat { .. }) {
                out.push(m);
            }
        }
        out
    }

    fn greeted(faults: &str) -> BridgeSim {
        let mut s = sim(faults);
        s.client_connected(0.0);
        let out = talk(&mut s, &["HELLO 1 1".into(), "ENABLE 2".into()], 0.0);
        assert_eq!(out[1], BridgeMsg::Enabled { id: RequestId(2) });
        s
    }

    fn tilt_move(to_phi: f64, min_s: f64) -> Vec<String> {
        let l = SafetyLimits::default();
        let t = min_jerk_move(START, Pose::new(START.y_m, 0.0, to_phi), 1.0 / 60.0, &l, 0.5, min_s);
        let safe = check(t, &l, START).unwrap();
        encode_upload(RequestId(10), 0.0, &safe, false)
    }

    #[test]
    fn commands_before_hello_are_refused_but_estop_is_not() {
        let mut s = sim("");
        s.client_connected(0.0);
        let out = talk(&mut s, &["START 4".into(), "ESTOP 5".into(), "HELLO 6 99".into()], 0.0);
        assert!(matches!(&out[0], BridgeMsg::Err { id: Some(RequestId(4)), code: ErrorCode::State, .. }));
        assert_eq!(out[1], BridgeMsg::EStop { id: Some(RequestId(5)) });
        assert!(matches!(&out[2], BridgeMsg::Err { id: Some(RequestId(6)), code: ErrorCode::Version, .. }));
        assert_eq!(s.mode(), ArmMode::EStop);
    }

    #[test]
    fn uploads_are_validated_with_typed_codes() {
        let mut s = greeted("");
        let elsewhere = ["TRAJ 10 2 0.1 0.0", "PT 10 0 0.0 -0.3 0.0 0.3", "PT 10 1 0.1 -0.3 0.0 0.3", "END 10"];
        let out = talk(&mut s, &elsewhere.map(String::from), 0.1);
        assert!(
            matches!(&out[0], BridgeMsg::Rejected { id: RequestId(10), code: ErrorCode::StartPose, .. }),
            "{out:?}"
        );
        let mut short = tilt_move(1.0, 0.5);
        short.remove(3);
        let out = talk(&mut s, &short, 0.2);
        assert!(matches!(&out[0], BridgeMsg::Rejected { code: ErrorCode::Count, .. }), "{out:?}");
        let jump = ["TRAJ 11 2 0.1 0.0", "PT 11 0 0.0 -0.34 0.0 0.3", "PT 11 1 0.1 -0.34 0.0 2.3", "END 11"];
        let out = talk(&mut s, &jump.map(String::from), 0.3);
        assert!(matches!(&out[0], BridgeMsg::Rejected { code: ErrorCode::Limit, .. }), "{out:?}");
        let back = ["TRAJ 12 2 0.1 0.0", "PT 12 0 0.0 -0.34 0.0 0.3", "PT 12 1 0.0 -0.34 0.0 0.3", "END 12"];
        let out = talk(&mut s, &back.map(String::from), 0.4);
        assert!(matches!(&out[0], BridgeMsg::Rejected { code: ErrorCode::TimeOrder, .. }), "{out:?}");
        let one = ["TRAJ 13 1 0.1 0.0", "PT 13 0 0.0 -0.34 0.0 0.3", "END 13"];
        let out = talk(&mut s, &one.map(String::from), 0.5);
        assert!(matches!(&out[0], BridgeMsg::Rejected { code: ErrorCode::Empty, .. }), "{out:?}");
        let x = ["TRAJ 14 2 0.1 0.5", "PT 14 0 0.0 -0.34 0.0 0.3", "PT 14 1 0.1 -0.34 0.0 0.3", "END 14"];
        let out = talk(&mut s, &x.map(String::from), 0.6);
        assert!(matches!(&out[0], BridgeMsg::Rejected { code: ErrorCode::Limit, .. }), "{out:?}");
        // Interrupted: the START is answered, the upload at its END, once.
        let interrupted =
            ["TRAJ 15 2 0.1 0.0", "PT 15 0 0.0 -0.34 0.0 0.3", "START 16", "PT 15 1 0.1 -0.34 0.0 0.3", "END 15"];
        let out = talk(&mut s, &interrupted.map(String::from), 0.7);
        assert_eq!(out.len(), 2, "{out:?}");
        assert!(matches!(&out[0], BridgeMsg::Err { id: Some(RequestId(16)), code: ErrorCode::NoTrajectory, .. }));
        assert!(matches!(&out[1], BridgeMsg::Rejected { id: RequestId(15), code: ErrorCode::Syntax, .. }));
        // A new TRAJ answers the unfinished one at once.
        let replaced = ["TRAJ 18 2 0.1 0.0", "TRAJ 19 2 0.1 0.0"];
        let out = talk(&mut s, &replaced.map(String::from), 0.75);
        assert!(matches!(&out[..], [BridgeMsg::Rejected { id: RequestId(18), code: ErrorCode::Syntax, .. }]));
        let rest = ["PT 19 0 0.0 -0.34 0.0 0.3", "PT 19 1 0.1 -0.34 0.0 0.3", "END 19"];
        assert_eq!(talk(&mut s, &rest.map(String::from), 0.76), [BridgeMsg::Accepted { id: RequestId(19) }]);
        // An e-stop inside an upload: the e-stop at once, the upload refused at its END.
        let estopped =
            ["TRAJ 20 2 0.1 0.0", "PT 20 0 0.0 -0.34 0.0 0.3", "ESTOP 21", "PT 20 1 0.1 -0.34 0.0 0.3", "END 20"];
        let out = talk(&mut s, &estopped.map(String::from), 0.77);
        assert_eq!(out[0], BridgeMsg::EStop { id: Some(RequestId(21)) });
        assert!(
            matches!(&out[1..], [BridgeMsg::Rejected { id: RequestId(20), code: ErrorCode::EStop, .. }]),
            "{out:?}"
        );
        let out = talk(&mut s, &["RESET 22".into(), "ENABLE 23".into()], 0.78);
        assert_eq!(out, [BridgeMsg::Released { id: RequestId(22) }, BridgeMsg::Enabled { id: RequestId(23) }]);
        let out = talk(&mut s, &["PT 17 0 NaN 0.0 0.0 0.0".into()], 0.8);
        assert!(matches!(&out[0], BridgeMsg::Err { id: Some(RequestId(17)), code: ErrorCode::NonFinite, .. }));
        assert_eq!(s.stats().accepted, 1);
        assert_eq!(s.pose(), START);
    }

    #[test]
    fn a_pour_fills_the_bench_with_the_models_grams() {
        let mut s = greeted("");
        let up = tilt_move(2.2, 0.5);
        let out = talk(&mut s, &up, 0.0);
        assert_eq!(out, [BridgeMsg::Accepted { id: RequestId(10) }]);
        let out = talk(&mut s, &["START 11".into()], 0.0);
        assert_eq!(out, [BridgeMsg::Started { id: RequestId(11) }]);
        // Halfway, part of it is in the glass.
        let mut t = 0.0;
        let mut done = None;
        while done.is_none() && t < 30.0 {
            t += 0.05;
            s.line_in("HB 1", t);
            for m in talk(&mut s, &[], t) {
                if let BridgeMsg::Done { id, pose } = m {
                    done = Some((id, pose));
                }
            }
        }
        let (id, pose) = done.expect("done");
        assert_eq!(id, RequestId(11));
        assert_eq!(pose, Pose::new(START.y_m, 0.0, 2.2));
        let l = SafetyLimits::default();
        let traj = min_jerk_move(START, Pose::new(START.y_m, 0.0, 2.2), 1.0 / 60.0, &l, 0.5, 0.5);
        let col = |i: usize| -> Vec<f64> { traj.samples.iter().map(|x| x[i]).collect() };
        let trace = pouring::simulate(&PourGeometry::default(), &col(1), &col(2), &col(3), traj.dt_s).unwrap();
        let expected_g = trace.total_target() * 250.0;
        let got = s.bench.state().liquid_g;
        assert!(expected_g > 1.0, "the tilt pours: {expected_g}");
        assert!((got - expected_g).abs() < 1e-9 * expected_g.max(1.0), "{got} vs {expected_g}");
    }

    #[test]
    fn the_watchdog_stops_the_arm_and_closes() {
        let mut s = greeted("");
        talk(&mut s, &tilt_move(1.0, 3.0), 0.0);
        talk(&mut s, &["START 11".into()], 0.0);
        let out = talk(&mut s, &[], 0.6);
        assert!(
            matches!(&out[..], [BridgeMsg::Fault { id: Some(RequestId(11)), code: FaultCode::Watchdog, .. }]),
            "{out:?}"
        );
        assert!(s.poll_close().is_some());
        assert_eq!(s.mode(), ArmMode::Disabled);
        s.client_disconnected(0.7);
        let held = s.pose();
        assert!(held.phi_rad > START.phi_rad && held.phi_rad < 1.0, "{held:?}");
        // A new client finds the arm where it stopped.
        s.client_connected(1.0);
        let out = talk(&mut s, &["HELLO 20 1".into(), "STATE 21".into()], 1.0);
        assert_eq!(out[1], BridgeMsg::State { id: RequestId(21), mode: ArmMode::Disabled, pose: held });
    }

    #[test]
    fn invalid_arguments_are_refused() {
        let spec = FaultSpec::default();
        let g = PourGeometry::default();
        let l = SafetyLimits::default();
        let s = BridgeSim::new(Bench::default(), g.clone(), 250.0, START, l.clone(), spec.clone(), 1, 0.0);
        assert!(s.validate().unwrap_err().contains("time_scale"));
        let s = BridgeSim::new(Bench::default(), g, f64::NAN, START, l, spec, 1, 1.0);
        assert!(s.validate().unwrap_err().contains("fill_g"));
        assert!(serve_bridge_tcp(s, "127.0.0.1:0").is_err());
    }
}
