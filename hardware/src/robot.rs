//! The client of the PA-10 bridge (`hardware/PROTOCOL.md`): a sans-IO [`ClientCore`] that
//! turns the session's [`RobotCommand`]s into protocol lines and the bridge's lines into
//! [`RobotEvent`]s, and a threaded shell, [`RobotClient`], that carries it over TCP and
//! reconnects.
//!
//! ## The second line of defence
//!
//! The core holds [`SafetyLimits`] from the hardware config (not the session's), tightened
//! by the bridge's own `LIMITS` where those are tighter ([`ClientCore::effective_limits`]),
//! and the arm's last reported pose (from `STATE`, `PROGRESS`, `DONE` and `STOPPED`, in
//! arrival order). Every upload is re-checked with [`SafeTrajectory::recheck`] against
//! those limits and that pose *before* a byte of it is queued; a refusal, or an unknown
//! pose, becomes `RobotEvent::Rejected { reason: "client check (hardware limits): …" }`
//! and nothing goes on the wire.
//!
//! ## The third gate: the bridge's mode
//!
//! The core mirrors the bridge's mode from what the bridge says (`STATE`, `READY`,
//! `ENABLED`, `STARTED`, `DONE`, `FAULT`, `ESTOP`; a `STOP` ends a motion in `READY`; after
//! an `ERR` or a `RELEASED` the mode is unknown and a `STATE` is asked). `TRAJ` and `START`
//! go on the wire only while that mode is `READY`; otherwise they are refused at once with
//! a [`ClientRefusal`] — whatever the session believes. A `FAULT` that names no `START` in
//! flight is passed on as the arm's (`id: None`), so the session never takes it for a
//! stale reply.
//!
//! ## No silent outage
//!
//! A link that stays down or in its handshake for `connect_deadline_s` (nothing listening,
//! no `WELCOME`, a link that keeps dropping) is reported once per outage as
//! `Fault { id: None, RobotDisconnected, "… not reachable for … s: <cause>" }`. A panic of
//! the worker thread becomes `Fault` and `Disconnected`; later commands are refused.
//!
//! ## Decisions (documented in `hardware/PROTOCOL.md` too)
//!
//! * Replies to the session's commands are passed on with their ids exactly as received,
//!   duplicates and unknown ids included: the session checks every id against its request
//!   in flight and records the stale ones. An `ERR` for an id the client never sent
//!   becomes a `Fault` with that id (which the session records as stale).
//! * Replies to the client's own handshake requests (ids from [`INTERNAL_ID_BASE`]) that
//!   match no pending request are counted ([`ClientStats::stray_replies`]) and otherwise
//!   dropped; their poses still update the last known pose.
//! * A malformed, overlong or non-finite line from the bridge breaks the link: a bridge
//!   that sends garbage cannot be trusted to report poses. The core reports
//!   `Fault { kind: RobotFault, message: "bridge sent a malformed line …" }` and
//!   `Disconnected`, asks its shell to close the connection, and the shell reconnects
//!   (the bridge stops the arm when a link drops).
//! * Heartbeat: `HB <seq>` every `heartbeat_interval_s`. No line from the bridge for
//!   `watchdog_s` ⇒ `Fault { kind: Watchdog, message: "bridge silent for … s" }`, then
//!   `Disconnected`, close, reconnect.
//! * Link-level faults carry the id of the session command in flight (the last one sent
//!   and not yet answered), `None` when there is none.
//! * Reply timeouts of the session's commands are the session's business (its upload,
//!   motion and stop timers). The core times only its own handshake requests
//!   (`reply_timeout_s`): a bridge that does not answer them is dropped and reconnected.
//! * Commands while the link is not up are answered at once: an upload with `Rejected`,
//!   the others with `Fault { kind: RobotDisconnected }`. A software e-stop while
//!   disconnected is also latched and sent first thing on the next connection.
//! * Events are only passed on between `Connected` and `Disconnected`; what a bridge says
//!   before the handshake completes (`READY`, `FAULT`, …) is counted
//!   ([`ClientStats::early_events`]), and the `STATE` reply that completes it reports the
//!   mode.
//!
//! ## What this module does not do
//!
//! It decides nothing about the session (retries, timeouts of motions, what a fault
//! means): it refuses, forwards and reports. It is not safety-rated; the arm's hard-wired
//! e-stop stays mandatory.

use std::collections::{BTreeMap, VecDeque};
use std::fmt::Write as _;

use serde::{Deserialize, Serialize};

use pourlab::session::fault::{FaultKind, LinkCause};
use pourlab::session::protocol::{RefusedBy, RequestId, RobotCommand, RobotEvent};
use pourlab::session::safety::{LimitsError, Pose, SafeTrajectory, SafetyLimits};

use crate::bridge::{
    ArmMode, BridgeMsg, CARTESIAN_VERSION, ClientMsg, ErrorCode, LineBuffer, MAX_LINE_BYTES, PROTOCOL_VERSION,
    ProtocolError, encode_upload, parse_bridge,
};

/// The client's own requests (handshake, state, enable) use ids from here up, so they
/// never collide with the session's ids (which count from 0).
pub const INTERNAL_ID_BASE: u64 = 1 << 63;

/// Prefix of every reason the client's own check gives.
pub const CLIENT_CHECK: &str = "client check (hardware limits)";

/// How many of the session's request ids the core remembers (to map an `ERR` to the
/// command it refuses).
const REMEMBERED_REQUESTS: usize = 256;

/// Timing and geometry of the robot client (the hardware config's `robot` section).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotSettings {
    /// Interval between heartbeats the client sends (s).
    pub heartbeat_interval_s: f64,
    /// Longest silence of the bridge before the link counts as lost (s).
    pub watchdog_s: f64,
    /// Longest wait for the reply to one of the client's own handshake requests (s).
    pub reply_timeout_s: f64,
    /// Longest wait for a TCP connection (s).
    pub connect_timeout_s: f64,
    /// Wait between connection attempts (s).
    pub reconnect_interval_s: f64,
    /// Longest the link may stay down or in its handshake before the session is told, with
    /// the cause (nothing listening, no `WELCOME`, a link that keeps dropping) (s).
    pub connect_deadline_s: f64,
    /// The fixed x of the wrist plane the trajectories are in (m), sent with every upload.
    pub x_m: f64,
}

impl Default for RobotSettings {
    fn default() -> Self {
        Self {
            heartbeat_interval_s: 0.1,
            watchdog_s: 0.5,
            reply_timeout_s: 2.0,
            connect_timeout_s: 3.0,
            reconnect_interval_s: 1.0,
            connect_deadline_s: 10.0,
            x_m: 0.0,
        }
    }
}

/// Robot settings or limits that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RobotError {
    /// A setting is out of range.
    #[error("robot setting `{field}` = {value} is invalid: expected {expected}")]
    Setting {
        /// Name of the setting in the `robot` section (`"watchdog_s"`), as listed in `RANGES`.
        field: &'static str,
        /// The value found, in the setting's unit (s; m for `x_m`).
        value: f64,
        /// What a valid value looks like.
        expected: String,
    },
    /// The hardware limits are invalid.
    #[error("robot client hardware limits: {0}")]
    Limits(#[from] LimitsError),
}

impl RobotSettings {
    /// The range every field must lie in, `(field, min, max, unit)`; `validate` checks
    /// them. Upper bounds keep every conversion to a `Duration` exact and the watchdog a
    /// watchdog (a silence of minutes is not one).
    pub const RANGES: [(&'static str, f64, f64, &'static str); 7] = [
        ("heartbeat_interval_s", 0.01, 5.0, "s"),
        ("watchdog_s", 0.05, 30.0, "s"),
        ("reply_timeout_s", 0.01, 60.0, "s"),
        ("connect_timeout_s", 0.01, 60.0, "s"),
        ("reconnect_interval_s", 0.01, 600.0, "s"),
        ("connect_deadline_s", 0.1, 3600.0, "s"),
        ("x_m", -2.0, 2.0, "m"),
    ];

    fn field(&self, name: &str) -> f64 {
        match name {
            "heartbeat_interval_s" => self.heartbeat_interval_s,
            "watchdog_s" => self.watchdog_s,
            "reply_timeout_s" => self.reply_timeout_s,
            "connect_timeout_s" => self.connect_timeout_s,
            "reconnect_interval_s" => self.reconnect_interval_s,
            "connect_deadline_s" => self.connect_deadline_s,
            _ => self.x_m,
        }
    }

    /// Checks every field against [`Self::RANGES`], the watchdog at least twice the
    /// heartbeat interval, and the connect deadline at least one connection attempt long.
    /// The error names the field, its value and the range.
    pub fn validate(&self) -> Result<(), RobotError> {
        for (field, min, max, unit) in Self::RANGES {
            let value = self.field(field);
            if !(value.is_finite() && value >= min && value <= max) {
                return Err(RobotError::Setting { field, value, expected: format!("in [{min}, {max}] {unit}") });
            }
        }
        if self.watchdog_s < 2.0 * self.heartbeat_interval_s {
            return Err(RobotError::Setting {
                field: "watchdog_s",
                value: self.watchdog_s,
                expected: format!(
                    "at least twice heartbeat_interval_s = {} s (a heartbeat may be late)",
                    self.heartbeat_interval_s
                ),
            });
        }
        if self.connect_deadline_s < self.connect_timeout_s {
            return Err(RobotError::Setting {
                field: "connect_deadline_s",
                value: self.connect_deadline_s,
                expected: format!("at least connect_timeout_s = {} s", self.connect_timeout_s),
            });
        }
        Ok(())
    }
}

/// Why the client refused to put a session command on the wire (the third gate, after
/// the session's and before the bridge's). The event the session gets carries its text.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClientRefusal {
    /// The link is down or its handshake is not finished.
    #[error("client: {what} was not sent: {} the robot bridge", if *connecting { "still connecting to" } else { "not connected to" })]
    NotConnected {
        /// The command (`"TRAJ"`, `"START"`).
        what: &'static str,
        /// The handshake is under way.
        connecting: bool,
    },
    /// The bridge's mode, as last reported, does not allow motion.
    #[error("client: {what} was not sent: the bridge last reported {} (motion needs READY)", mode.map(|m| m.token()).unwrap_or("no mode since its last fault, stop or reset"))]
    NotReady {
        /// The command held back (`"TRAJ"` or `"START"`).
        what: &'static str,
        /// The mode the bridge last reported (`None`: unknown, a `STATE` is asked).
        mode: Option<ArmMode>,
    },
    /// The client's own check of the trajectory against the hardware limits.
    #[error("{0}")]
    Check(String),
}

/// Where the link to the bridge is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkState {
    /// No connection: received bytes are ignored and motion commands refused.
    Down,
    /// Connected, handshake (`HELLO`, `LIMITS`, `STATE`, `ENABLE`) under way.
    Handshake,
    /// `Connected` was reported; the session's commands go out.
    Up,
}

/// Counters of what the core saw (for logs and the hardware panel).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ClientStats {
    /// Connections the shell reported open, each starting a handshake.
    pub connections: u64,
    /// Complete lines from the bridge, parsed or not (framing errors not counted).
    pub lines_in: u64,
    /// Lines taken for sending with [`ClientCore::poll_transmit`].
    pub lines_out: u64,
    /// Malformed, overlong or non-finite lines from the bridge (each broke the link).
    pub malformed: u64,
    /// Replies to handshake requests that were not pending (dropped).
    pub stray_replies: u64,
    /// Events from the bridge before the handshake completed (dropped).
    pub early_events: u64,
    /// Uploads the client's own check refused.
    pub client_refusals: u64,
    /// Times the core dropped the link (watchdog, malformed line, unanswered handshake).
    pub link_failures: u64,
}

/// The client's own requests.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Internal {
    Hello,
    Limits,
    State,
    /// A `STATE` that only refreshes the mirrored mode (after an `ERR`, a `REJECTED` or a
    /// `STOPPED`), without announcing a new connection.
    Refresh,
    Enable,
    EStop,
}

impl Internal {
    fn keyword(self) -> &'static str {
        match self {
            Self::Hello => "HELLO",
            Self::Limits => "LIMITS",
            Self::State | Self::Refresh => "STATE",
            Self::Enable => "ENABLE",
            Self::EStop => "ESTOP",
        }
    }
}

/// Kinds of the session's requests (to map an `ERR` to its event).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum SessionReq {
    Upload,
    Start,
    Stop,
    EStop,
    Reset,
}

impl SessionReq {
    fn keyword(self) -> &'static str {
        match self {
            Self::Upload => "TRAJ",
            Self::Start => "START",
            Self::Stop => "STOP",
            Self::EStop => "ESTOP",
            Self::Reset => "RESET",
        }
    }
}

/// The sans-IO client: feed it the connection's lifecycle, the bridge's bytes, the
/// session's commands and the clock; take lines to send, events for the session, and when
/// to call it again. Time is in seconds on any monotonic clock.
#[derive(Debug)]
pub struct ClientCore {
    limits: SafetyLimits,
    settings: RobotSettings,
    link: LinkState,
    lines: LineBuffer,
    last_pose: Option<Pose>,
    mode: Option<ArmMode>,
    bridge_limits: Option<SafetyLimits>,
    /// What uploads are re-checked against: the hardware config's limits, tightened by the
    /// bridge's `LIMITS` where those are tighter.
    effective: SafetyLimits,
    /// The fields the bridge's `LIMITS` tighten.
    bridge_tighter: Vec<&'static str>,
    bridge_text: Option<String>,
    transmit: VecDeque<String>,
    events: VecDeque<RobotEvent>,
    close: Option<String>,
    announced: bool,
    last_rx_s: f64,
    next_hb_s: f64,
    hb_seq: u64,
    next_internal: u64,
    internal: Vec<(RequestId, Internal, f64)>,
    requests: BTreeMap<RequestId, SessionReq>,
    in_flight: Option<RequestId>,
    estop_latched: bool,
    last_problem: Option<String>,
    last_refusal: Option<ClientRefusal>,
    /// The time scale the session runs at, if the bridge's must be checked against it.
    expected_time_scale: Option<f64>,
    /// The session's gate, to be compared with the bridge's `LIMITS`.
    session_limits: Option<SafetyLimits>,
    /// When the last connection was opened.
    last_connect_s: f64,
    /// Since when the link has not been up (session clock), and whether the session was
    /// told about this outage.
    down_since_s: Option<f64>,
    outage_reported: bool,
    /// The protocol version this connection asks for or speaks: 2 (joints) with an arm
    /// model in the hardware config's limits, 1 without one or after a bridge refused 2.
    version: u32,
    /// The arm's joints (rad) as the bridge last reported them (`JOINTS`, version 2).
    joints: Option<crate::bridge::Joints>,
    stats: ClientStats,
}

impl ClientCore {
    /// A core that re-checks uploads against `limits` (from the hardware config). Both
    /// `limits` and `settings` must be valid.
    pub fn new(limits: SafetyLimits, settings: RobotSettings) -> Result<Self, RobotError> {
        settings.validate()?;
        limits.validate()?;
        Ok(Self {
            effective: limits.clone(),
            limits,
            settings,
            link: LinkState::Down,
            lines: LineBuffer::new(MAX_LINE_BYTES),
            last_pose: None,
            mode: None,
            bridge_limits: None,
            bridge_tighter: Vec::new(),
            bridge_text: None,
            transmit: VecDeque::new(),
            events: VecDeque::new(),
            close: None,
            announced: false,
            last_rx_s: 0.0,
            next_hb_s: 0.0,
            hb_seq: 0,
            next_internal: INTERNAL_ID_BASE,
            internal: Vec::new(),
            requests: BTreeMap::new(),
            in_flight: None,
            estop_latched: false,
            last_problem: None,
            last_refusal: None,
            expected_time_scale: None,
            session_limits: None,
            last_connect_s: 0.0,
            down_since_s: None,
            outage_reported: false,
            version: CARTESIAN_VERSION,
            joints: None,
            stats: ClientStats::default(),
        })
    }

    /// The protocol version of the current (or last) connection: 2 when uploads carry the
    /// checked joint path, 1 when they carry Cartesian samples only.
    pub fn protocol_version(&self) -> u32 {
        self.version
    }

    /// The arm's joints (rad) as the bridge last reported them (version 2 only).
    pub fn joints(&self) -> Option<crate::bridge::Joints> {
        self.joints
    }

    /// The settings the core was made with (validated by [`ClientCore::new`]).
    pub fn settings(&self) -> &RobotSettings {
        &self.settings
    }

    /// The hardware config's limits.
    pub fn limits(&self) -> &SafetyLimits {
        &self.limits
    }

    /// What uploads are re-checked against: the hardware config's limits tightened by the
    /// bridge's `LIMITS`, and the fields the bridge sets.
    pub fn effective_limits(&self) -> (&SafetyLimits, &[&'static str]) {
        (&self.effective, &self.bridge_tighter)
    }

    /// Where the link is.
    pub fn link(&self) -> LinkState {
        self.link
    }

    /// The arm's last reported pose, if it ever reported one.
    pub fn last_pose(&self) -> Option<Pose> {
        self.last_pose
    }

    /// The bridge's mode as last reported or implied by its replies.
    pub fn bridge_mode(&self) -> Option<ArmMode> {
        self.mode
    }

    /// The bridge's own limits (its `LIMITS` reply on this or an earlier connection).
    pub fn bridge_limits(&self) -> Option<&SafetyLimits> {
        self.bridge_limits.as_ref()
    }

    /// What the bridge said it is (`WELCOME`'s text).
    pub fn bridge_text(&self) -> Option<&str> {
        self.bridge_text.as_deref()
    }

    /// A copy of the counters, which run from the core's creation and are never reset.
    pub fn stats(&self) -> ClientStats {
        self.stats
    }

    /// The last problem with the link (why it was dropped or could not be made).
    pub fn last_problem(&self) -> Option<&str> {
        self.last_problem.as_deref()
    }

    /// Records a problem the shell met (a failed connection attempt).
    pub fn note_problem(&mut self, problem: impl Into<String>) {
        self.last_problem = Some(problem.into());
    }

    /// One line for logs and the hardware panel.
    pub fn describe(&self) -> String {
        let mut s = String::from("PA-10 bridge");
        if let Some(t) = &self.bridge_text
            && !t.is_empty()
        {
            let _ = write!(s, " `{t}`");
        }
        let link = match self.link {
            LinkState::Down => "not connected",
            LinkState::Handshake => "connecting",
            LinkState::Up => "connected",
        };
        let form = if self.version >= PROTOCOL_VERSION { "joints" } else { "Cartesian" };
        let _ = write!(s, " (protocol {}, {form}): {link}", self.version);
        if self.link == LinkState::Up
            && let Some(m) = self.mode
        {
            let _ = write!(s, ", {}", m.token().to_lowercase());
        }
        if let Some(p) = self.last_pose {
            let _ = write!(s, "; arm at y {:.4} m, z {:.4} m, phi {:.4} rad", p.y_m, p.z_m, p.phi_rad);
        }
        if let Some(q) = self.joints {
            let joints: Vec<String> = pourlab::kinematics::JOINT_NAMES
                .iter()
                .zip(q)
                .map(|(n, v)| format!("{n} {:.1}°", v.to_degrees()))
                .collect();
            let _ = write!(s, "; joints {}", joints.join(" "));
        }
        let st = &self.stats;
        let _ = write!(s, "; {} connection(s)", st.connections);
        for (n, what) in [
            (st.malformed, "malformed line(s)"),
            (st.stray_replies, "stray repl(ies)"),
            (st.early_events, "early event(s)"),
            (st.client_refusals, "upload(s) refused by the client check"),
        ] {
            if n > 0 {
                let _ = write!(s, ", {n} {what}");
            }
        }
        if !self.bridge_tighter.is_empty() {
            let _ = write!(
                s,
                "; the bridge's LIMITS are tighter than the hardware config on {} (uploads are checked against them)",
                self.bridge_tighter.join(", ")
            );
        }
        if let Some(p) = &self.last_problem {
            let _ = write!(s, "; last problem: {p}");
        }
        s
    }

    // ---------------------------------------------------------------- connection lifecycle

    /// A connection to the bridge is open at `now_s`: the handshake starts (a latched
    /// e-stop goes out first).
    pub fn connected(&mut self, now_s: f64) {
        self.lines = LineBuffer::new(MAX_LINE_BYTES);
        self.transmit.clear();
        self.internal.clear();
        self.in_flight = None;
        self.close = None;
        self.announced = false;
        self.link = LinkState::Handshake;
        self.last_connect_s = now_s;
        self.last_rx_s = now_s;
        self.next_hb_s = now_s + self.settings.heartbeat_interval_s;
        self.stats.connections += 1;
        if self.estop_latched {
            self.estop_latched = false;
            self.internal_request(Internal::EStop, now_s);
        }
        self.version = if self.limits.arm.is_some() { PROTOCOL_VERSION } else { CARTESIAN_VERSION };
        self.joints = None;
        self.internal_request(Internal::Hello, now_s);
    }

    /// The connection closed or failed (`cause`), as the shell saw it. Reports
    /// `Disconnected` if `Connected` was reported on it.
    pub fn connection_lost(&mut self, cause: LinkCause) {
        if self.link != LinkState::Down {
            self.go_down(format!("connection lost: {cause}"), None, cause);
        }
    }

    /// Once, after the core dropped the link: why. The shell closes the connection.
    pub fn poll_close(&mut self) -> Option<String> {
        self.close.take()
    }

    fn go_down(&mut self, problem: String, fault: Option<FaultKind>, cause: LinkCause) {
        if self.announced {
            // a new outage starts (its clock at the next `handle_timeout`)
            self.down_since_s = None;
            self.outage_reported = false;
            if let Some(kind) = fault {
                self.events.push_back(RobotEvent::Fault { id: self.in_flight, kind, message: problem.clone() });
            }
            self.events.push_back(RobotEvent::Disconnected { cause });
        }
        self.link = LinkState::Down;
        self.announced = false;
        self.internal.clear();
        self.in_flight = None;
        self.transmit.clear();
        self.mode = None;
        self.last_problem = Some(problem);
    }

    fn fail_link(&mut self, kind: FaultKind, cause: LinkCause, problem: String) {
        if self.link == LinkState::Down {
            return;
        }
        self.stats.link_failures += 1;
        self.close = Some(problem.clone());
        self.go_down(problem, Some(kind), cause);
    }

    // ---------------------------------------------------------------- outgoing

    /// The next line to send (without terminator: append `\n`).
    pub fn poll_transmit(&mut self) -> Option<String> {
        let line = self.transmit.pop_front()?;
        self.stats.lines_out += 1;
        Some(line)
    }

    /// The next event for the session.
    pub fn poll_event(&mut self) -> Option<RobotEvent> {
        self.events.pop_front()
    }

    fn send(&mut self, msg: ClientMsg) {
        self.transmit.push_back(msg.to_string());
    }

    fn internal_request(&mut self, what: Internal, now_s: f64) {
        let id = RequestId(self.next_internal);
        self.next_internal = self.next_internal.wrapping_add(1).max(INTERNAL_ID_BASE);
        self.internal.push((id, what, now_s + self.settings.reply_timeout_s));
        self.send(match what {
            Internal::Hello => ClientMsg::Hello { id, version: self.version },
            Internal::Limits => ClientMsg::Limits { id },
            Internal::State | Internal::Refresh => ClientMsg::State { id },
            Internal::Enable => ClientMsg::Enable { id },
            Internal::EStop => ClientMsg::EStop { id },
        });
    }

    fn take_internal(&mut self, id: RequestId, what: Internal) -> bool {
        match self.internal.iter().position(|(i, w, _)| *i == id && *w == what) {
            Some(k) => {
                self.internal.remove(k);
                true
            }
            None => false,
        }
    }

    fn remember(&mut self, id: RequestId, what: SessionReq) {
        self.requests.insert(id, what);
        while self.requests.len() > REMEMBERED_REQUESTS {
            self.requests.pop_first();
        }
        self.in_flight = Some(id);
    }

    /// Carries out one of the session's commands at `now_s`. `TRAJ` and `START` go on
    /// the wire only while the link is up and the bridge's last reported mode is `READY`
    /// (the third gate); otherwise they are refused at once with a [`ClientRefusal`]
    /// (`Rejected` for an upload, `Fault` for a start).
    pub fn command(&mut self, cmd: &RobotCommand, _now_s: f64) {
        let up = self.link == LinkState::Up;
        match cmd {
            RobotCommand::Upload { id, trajectory, .. } => {
                let checked = match self.motion_refusal("TRAJ") {
                    Some(r) => Err(r),
                    None => self.client_check(trajectory),
                };
                let checked = match checked {
                    Ok(c) => c,
                    Err(r) => {
                        let ev = match &r {
                            // the bridge is not ready: a fault of the arm, so that the session
                            // waits for its READY instead of uploading again at once
                            ClientRefusal::NotReady { .. } => {
                                RobotEvent::Fault { id: Some(*id), kind: FaultKind::RobotFault, message: r.to_string() }
                            }
                            ClientRefusal::Check(_) => {
                                self.stats.client_refusals += 1;
                                RobotEvent::Rejected { id: *id, reason: r.to_string(), by: RefusedBy::Client }
                            }
                            ClientRefusal::NotConnected { .. } => {
                                RobotEvent::Rejected { id: *id, reason: r.to_string(), by: RefusedBy::Client }
                            }
                        };
                        self.events.push_back(ev);
                        self.last_refusal = Some(r);
                        return;
                    }
                };
                self.remember(*id, SessionReq::Upload);
                // what goes on the wire is what the client just checked
                let joints = self.version >= PROTOCOL_VERSION;
                self.transmit.extend(encode_upload(*id, self.settings.x_m, &checked, joints));
            }
            RobotCommand::Start { id, .. } => {
                if let Some(r) = self.motion_refusal("START") {
                    let kind = if up { FaultKind::RobotFault } else { FaultKind::RobotDisconnected };
                    self.events.push_back(RobotEvent::Fault { id: Some(*id), kind, message: r.to_string() });
                    self.last_refusal = Some(r);
                    return;
                }
                self.remember(*id, SessionReq::Start);
                self.send(ClientMsg::Start { id: *id });
            }
            RobotCommand::Stop { id } => self.simple(*id, SessionReq::Stop, up, ClientMsg::Stop { id: *id }),
            RobotCommand::Reset { id } => self.simple(*id, SessionReq::Reset, up, ClientMsg::Reset { id: *id }),
            RobotCommand::EStop { id } => {
                if self.link == LinkState::Down {
                    self.estop_latched = true;
                    let message = format!(
                        "{}; the e-stop is sent first thing on the next connection (the bridge stops the arm \
                         whenever its link drops)",
                        self.not_up("the e-stop")
                    );
                    self.events.push_back(RobotEvent::Fault {
                        id: Some(*id),
                        kind: FaultKind::RobotDisconnected,
                        message,
                    });
                } else {
                    self.remember(*id, SessionReq::EStop);
                    self.send(ClientMsg::EStop { id: *id });
                }
            }
        }
    }

    /// Why `what` (`TRAJ` or `START`) may not go on the wire now, if it may not.
    fn motion_refusal(&self, what: &'static str) -> Option<ClientRefusal> {
        match self.link {
            LinkState::Down => Some(ClientRefusal::NotConnected { what, connecting: false }),
            LinkState::Handshake => Some(ClientRefusal::NotConnected { what, connecting: true }),
            LinkState::Up if self.mode == Some(ArmMode::Ready) => None,
            LinkState::Up => Some(ClientRefusal::NotReady { what, mode: self.mode }),
        }
    }

    /// Refuse a bridge whose `LIMITS` are tighter than `session` (the session's own gate) in
    /// any field: the session would plan trajectories the client refuses, trial after
    /// trial. The refusal names every such field with each layer's number
    /// ([`crate::config::limit_table`]).
    pub fn expect_session_limits(&mut self, session: SafetyLimits) {
        self.session_limits = Some(session);
    }

    /// Refuse a bridge that does not run at `time_scale` (session seconds per wall second).
    /// A bridge declares its time scale as the last token of its `WELCOME` text,
    /// `time-scale=<x>` (the simulators do); a bridge that declares none runs in real time
    /// (1). On a mismatch the link is dropped and the session told once, with both numbers:
    /// a session at another pace than the arm's would time motions out mid-pour, or wait
    /// too long for a stopped one.
    pub fn expect_time_scale(&mut self, time_scale: f64) {
        self.expected_time_scale = Some(time_scale);
    }

    /// The last refusal of the client's own gates.
    pub fn last_refusal(&self) -> Option<&ClientRefusal> {
        self.last_refusal.as_ref()
    }

    fn simple(&mut self, id: RequestId, what: SessionReq, up: bool, msg: ClientMsg) {
        if up {
            self.remember(id, what);
            self.send(msg);
        } else {
            let message = self.not_up(what.keyword());
            self.events.push_back(RobotEvent::Fault { id: Some(id), kind: FaultKind::RobotDisconnected, message });
        }
    }

    fn not_up(&self, what: &str) -> String {
        let state = if self.link == LinkState::Handshake { "still connecting to" } else { "not connected to" };
        format!("client: {what} was not sent: {state} the robot bridge")
    }

    /// The second line of defence: the trajectory against the hardware limits and the
    /// last reported pose (with the hardware config's arm model: its joint path, as given
    /// or solved), as the trajectory to send.
    fn client_check(&self, trajectory: &SafeTrajectory) -> Result<SafeTrajectory, ClientRefusal> {
        let Some(pose) = self.last_pose else {
            return Err(ClientRefusal::Check(format!(
                "{CLIENT_CHECK}: the arm's pose is unknown (the bridge never reported one)"
            )));
        };
        let checked = trajectory.rechecked(&self.effective, pose).map_err(|r| {
            let list: Vec<String> = r.violations.iter().map(ToString::to_string).collect();
            let by_bridge = if self.bridge_tighter.is_empty() {
                String::new()
            } else {
                format!(" (the bridge's LIMITS set {})", self.bridge_tighter.join(", "))
            };
            ClientRefusal::Check(format!("{CLIENT_CHECK}: {}{by_bridge}", list.join("; ")))
        })?;
        if self.version >= PROTOCOL_VERSION {
            // the joints go on the wire: they must start where the arm's joints are (the
            // same neck pose has many postures), as the bridge last reported them
            let Some(path) = checked.joints() else {
                return Err(ClientRefusal::Check(format!("{CLIENT_CHECK}: no joint path to send with protocol 2")));
            };
            let Some(now) = self.joints else {
                return Err(ClientRefusal::Check(format!(
                    "{CLIENT_CHECK}: the arm's joints are unknown (the bridge has not reported JOINTS)"
                )));
            };
            let tolerance = self.effective.start_tolerance_rad;
            if let Some(first) = path.joints_rad.first()
                && let Some((j, off)) = pourlab::kinematics::first_joint_apart(first, &now, tolerance)
            {
                return Err(ClientRefusal::Check(format!(
                    "{CLIENT_CHECK}: joint {} of the first sample is {off:.4} rad from the arm's (tolerance {tolerance} rad)",
                    pourlab::kinematics::JOINT_NAMES[j]
                )));
            }
        }
        Ok(checked)
    }

    /// Asks the bridge for its mode (after something that leaves it unknown).
    fn refresh_mode(&mut self, now_s: f64) {
        self.mode = None;
        self.ask_mode(now_s);
    }

    /// Asks the bridge for its mode, keeping the mirrored one until the reply.
    fn ask_mode(&mut self, now_s: f64) {
        if self.announced && !self.internal.iter().any(|(_, w, _)| *w == Internal::Refresh) {
            self.internal_request(Internal::Refresh, now_s);
        }
    }

    // ---------------------------------------------------------------- incoming

    /// Bytes received from the bridge at `now_s`.
    pub fn receive(&mut self, bytes: &[u8], now_s: f64) {
        if self.link == LinkState::Down {
            return;
        }
        self.lines.push(bytes);
        while let Some(next) = self.lines.next_line() {
            match next {
                Ok(line) => self.line_in(&line, now_s),
                Err(e) => {
                    self.last_rx_s = now_s;
                    self.malformed(&e, None);
                }
            }
            if self.link == LinkState::Down {
                break;
            }
        }
    }

    /// One complete line (without terminator) received from the bridge at `now_s`.
    pub fn line_in(&mut self, line: &str, now_s: f64) {
        if self.link == LinkState::Down {
            return;
        }
        self.stats.lines_in += 1;
        self.last_rx_s = now_s;
        match parse_bridge(line) {
            Ok(msg) => self.on_msg(msg, now_s),
            Err(e) => self.malformed(&e, Some(line)),
        }
    }

    fn malformed(&mut self, e: &ProtocolError, line: Option<&str>) {
        self.stats.malformed += 1;
        let shown = match line {
            Some(l) => format!(": `{}`", crate::bridge::sanitize_text(l, 80)),
            None => String::new(),
        };
        self.fail_link(
            FaultKind::RobotFault,
            link_cause(e),
            format!("bridge sent a malformed line ({e}){shown}; the link is dropped and made again"),
        );
    }

    fn deliver(&mut self, ev: RobotEvent) {
        if self.announced {
            self.events.push_back(ev);
        } else {
            self.stats.early_events += 1;
        }
    }

    fn answered(&mut self, id: RequestId) {
        if self.in_flight == Some(id) {
            self.in_flight = None;
        }
    }

    fn stray(&mut self) {
        self.stats.stray_replies += 1;
    }

    fn on_msg(&mut self, msg: BridgeMsg, now_s: f64) {
        match msg {
            BridgeMsg::Heartbeat { .. } => {}
            BridgeMsg::Joints { joints_rad, .. } => {
                if self.version >= PROTOCOL_VERSION && joints_rad.iter().all(|q| q.is_finite()) {
                    self.joints = Some(joints_rad);
                } else {
                    self.stray();
                }
            }
            BridgeMsg::Welcome { id, version, text } => {
                if !self.take_internal(id, Internal::Hello) {
                    return self.stray();
                }
                if version != self.version {
                    let problem = format!("bridge speaks protocol version {version}, the client {}", self.version);
                    return self.fail_link(
                        FaultKind::RobotFault,
                        LinkCause::Refused { problem: problem.clone() },
                        problem,
                    );
                }
                if let Some(expected) = self.expected_time_scale {
                    let declared = declared_time_scale(&text);
                    if (declared - expected).abs() > 1e-9 * expected.abs().max(1.0) {
                        let message = format!(
                            "the bridge runs at {declared}× real time (its WELCOME: `{}`), this session at \
                             {expected}×: run the session with --speed {declared} (a real bridge runs in real time: \
                             --speed 1)",
                            crate::bridge::sanitize_text(&text, 80)
                        );
                        return self.refuse_bridge(message);
                    }
                }
                self.bridge_text = Some(text);
                self.internal_request(Internal::Limits, now_s);
                self.internal_request(Internal::State, now_s);
            }
            BridgeMsg::Limits { id, limits } => {
                if self.take_internal(id, Internal::Limits) {
                    let (effective, tighter) = self.limits.intersect(&limits);
                    self.effective = effective;
                    self.bridge_tighter = tighter;
                    if let Some(session) = &self.session_limits {
                        let loose: Vec<String> = crate::config::limit_table(session, &self.limits, Some(&limits))
                            .iter()
                            .filter(|r| r.session_too_loose())
                            .map(|r| r.describe())
                            .collect();
                        if !loose.is_empty() {
                            self.bridge_limits = Some(limits);
                            let message = format!(
                                "the session's safety allows more than the layers below it ({}): lower the \
                                 session config's `safety` to the numbers in force, or it plans trajectories \
                                 that are refused",
                                loose.join("; ")
                            );
                            return self.refuse_bridge(message);
                        }
                    }
                    self.bridge_limits = Some(limits);
                } else {
                    self.stray();
                }
            }
            BridgeMsg::State { id, mode, pose } => {
                self.last_pose = Some(pose);
                if self.take_internal(id, Internal::State) {
                    self.synced(mode, pose, now_s);
                } else if self.take_internal(id, Internal::Refresh) {
                    self.refreshed(mode);
                } else {
                    self.stray();
                }
            }
            BridgeMsg::Enabled { id } => {
                if self.take_internal(id, Internal::Enable) {
                    self.mode = Some(ArmMode::Ready);
                    self.deliver(RobotEvent::Ready);
                } else {
                    self.stray();
                }
            }
            BridgeMsg::Disabled { .. } => self.stray(),
            BridgeMsg::Accepted { id } => {
                self.answered(id);
                self.deliver(RobotEvent::Accepted { id });
            }
            BridgeMsg::Rejected { id, code, text } => {
                self.answered(id);
                self.deliver(RobotEvent::Rejected { id, reason: bridge_reason(code, &text), by: RefusedBy::Bridge });
                // a refusal may mean the bridge is not where the client thinks (STATE, BUSY)
                self.refresh_mode(now_s);
            }
            BridgeMsg::Started { id } => {
                // only the START in flight moves the mirror: a late or stray STARTED does not
                if self.in_flight == Some(id) && self.mode == Some(ArmMode::Ready) {
                    self.mode = Some(ArmMode::Moving);
                }
                self.deliver(RobotEvent::Started { id });
            }
            BridgeMsg::Progress { id, t_s, pose } => {
                self.last_pose = Some(pose);
                self.deliver(RobotEvent::Progress { id, t_s, pose });
            }
            BridgeMsg::Done { id, pose } => {
                self.last_pose = Some(pose);
                // only the end of the motion in flight makes the mirror READY: a duplicated
                // or stale DONE after a FAULT must not
                if self.in_flight == Some(id) && self.mode == Some(ArmMode::Moving) {
                    self.mode = Some(ArmMode::Ready);
                }
                self.answered(id);
                self.deliver(RobotEvent::Done { id, pose });
            }
            BridgeMsg::Stopped { id, pose } => {
                self.last_pose = Some(pose);
                // a stop ends a motion in READY; a held fault or an e-stop stays until the
                // bridge's STATE (asked now) says otherwise
                if self.mode == Some(ArmMode::Moving) {
                    self.mode = Some(ArmMode::Ready);
                }
                self.answered(id);
                self.deliver(RobotEvent::Stopped { id, pose });
                self.ask_mode(now_s);
            }
            BridgeMsg::EStop { id } => {
                if let Some(id) = id {
                    self.take_internal(id, Internal::EStop);
                    self.answered(id);
                }
                self.mode = Some(ArmMode::EStop);
                self.in_flight = None;
                self.deliver(RobotEvent::EStop);
            }
            BridgeMsg::Released { id } => {
                self.answered(id);
                if self.announced {
                    self.mode = None;
                    self.events.push_back(RobotEvent::EStopReleased);
                    self.internal_request(Internal::State, now_s);
                } else {
                    self.stats.early_events += 1;
                }
            }
            BridgeMsg::Ready => {
                // an e-stop is left only by RESET (then STATE): a READY in e-stop is not believed
                if self.announced && self.mode != Some(ArmMode::EStop) {
                    self.mode = Some(ArmMode::Ready);
                }
                self.deliver(RobotEvent::Ready);
            }
            BridgeMsg::Fault { id, code, text } => {
                if self.announced {
                    self.mode = Some(ArmMode::Fault);
                }
                // a fault names the START it interrupts; any other id (an old motion's) is
                // still a fault of the arm, reported as unsolicited
                let id = id.filter(|id| self.in_flight == Some(*id));
                if let Some(id) = id {
                    self.answered(id);
                }
                let message = if text.is_empty() { code.token().to_string() } else { format!("{code} {text}") };
                self.deliver(RobotEvent::Fault { id, kind: code.kind(), message });
            }
            BridgeMsg::Err { id, code, text } => self.on_err(id, code, &text, now_s),
        }
    }

    /// Refuses this bridge for good reason (`message` names both numbers): the session is
    /// told once per outage, the link is dropped (and made again, in case the bridge was
    /// changed meanwhile).
    fn refuse_bridge(&mut self, message: String) {
        if !self.outage_reported {
            self.outage_reported = true;
            let ev = RobotEvent::Fault { id: None, kind: FaultKind::RobotDisconnected, message: message.clone() };
            self.events.push_back(ev);
        }
        self.fail_link(FaultKind::RobotFault, LinkCause::Refused { problem: message.clone() }, message);
    }

    /// The reply to a mode refresh: the mirrored mode, and `Ready` for the session if the
    /// bridge is ready.
    fn refreshed(&mut self, mode: ArmMode) {
        self.mode = Some(mode);
        match mode {
            ArmMode::Ready => self.deliver(RobotEvent::Ready),
            ArmMode::EStop => self.deliver(RobotEvent::EStop),
            ArmMode::Disabled | ArmMode::Fault | ArmMode::Moving => {}
        }
    }

    /// The `STATE` reply of the handshake (or after `RELEASED`).
    fn synced(&mut self, mode: ArmMode, pose: Pose, now_s: f64) {
        if mode == ArmMode::Moving {
            let problem = "bridge reports MOVING to a new connection (it must stop the arm when a link drops)";
            return self.fail_link(
                FaultKind::RobotFault,
                LinkCause::Refused { problem: problem.into() },
                problem.into(),
            );
        }
        self.announced = true;
        self.link = LinkState::Up;
        self.down_since_s = None;
        self.outage_reported = false;
        self.mode = Some(mode);
        self.events.push_back(RobotEvent::Connected { pose });
        match mode {
            ArmMode::Ready => self.events.push_back(RobotEvent::Ready),
            ArmMode::Disabled => self.internal_request(Internal::Enable, now_s),
            ArmMode::EStop => self.events.push_back(RobotEvent::EStop),
            // READY follows when the fault clears.
            ArmMode::Fault | ArmMode::Moving => {}
        }
    }

    fn on_err(&mut self, id: Option<RequestId>, code: ErrorCode, text: &str, now_s: f64) {
        let reason = bridge_reason(code, text);
        let Some(id) = id else {
            let message = format!("bridge could not read a line the client sent: {reason}");
            self.deliver(RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message });
            // the session now waits for READY: ask whether the bridge is
            return self.refresh_mode(now_s);
        };
        if let Some(k) = self.internal.iter().position(|(i, _, _)| *i == id) {
            let (_, what, _) = self.internal.remove(k);
            // a bridge without joints: say so and speak the Cartesian version
            if what == Internal::Hello && code == ErrorCode::Version && self.version > CARTESIAN_VERSION {
                self.version = CARTESIAN_VERSION;
                self.last_problem = Some(format!(
                    "the bridge does not speak protocol {PROTOCOL_VERSION} ({reason}): uploads carry Cartesian samples \
                     only and the bridge does its own inverse kinematics, so the joints the arm runs are not the ones \
                     the client checked (it checks that some joint path within the limits exists)"
                ));
                return self.internal_request(Internal::Hello, now_s);
            }
            let problem = format!("bridge refused {}: {reason}", what.keyword());
            return match what {
                Internal::Hello | Internal::State => {
                    self.fail_link(FaultKind::RobotFault, LinkCause::Refused { problem: problem.clone() }, problem)
                }
                Internal::Limits | Internal::Refresh => self.last_problem = Some(problem),
                Internal::Enable | Internal::EStop => {
                    self.last_problem = Some(problem.clone());
                    self.deliver(RobotEvent::Fault { id: None, kind: FaultKind::RobotFault, message: problem });
                    self.refresh_mode(now_s);
                }
            };
        }
        self.answered(id);
        match self.requests.get(&id).copied() {
            Some(SessionReq::Upload) => {
                self.deliver(RobotEvent::Rejected { id, reason, by: RefusedBy::Bridge });
                self.refresh_mode(now_s);
            }
            Some(what) => {
                let message = format!("bridge refused {}: {reason}", what.keyword());
                self.deliver(RobotEvent::Fault { id: Some(id), kind: FaultKind::RobotFault, message });
                self.refresh_mode(now_s);
            }
            None => {
                let message = format!("{reason} (an ERR for {id}, which the client did not send)");
                self.deliver(RobotEvent::Fault { id: Some(id), kind: FaultKind::RobotFault, message });
            }
        }
    }

    // ---------------------------------------------------------------- time

    /// When [`Self::handle_timeout`] is due next (heartbeat, watchdog, a handshake reply,
    /// the connect deadline of an outage).
    pub fn poll_timeout(&self) -> Option<f64> {
        let outage = match (self.link, self.down_since_s) {
            (LinkState::Up, _) => None,
            _ if self.outage_reported => None,
            (_, Some(since)) => Some(since + self.settings.connect_deadline_s),
            // the clock of this outage starts at the next `handle_timeout`
            (_, None) => None,
        };
        if self.link == LinkState::Down {
            return outage;
        }
        let mut t = self.next_hb_s.min(self.last_rx_s + self.settings.watchdog_s);
        for (_, _, deadline) in &self.internal {
            t = t.min(*deadline);
        }
        Some(outage.map_or(t, |o| o.min(t)))
    }

    /// Lets time pass to `now_s`: the connect deadline of an outage, the watchdog,
    /// handshake reply timeouts, heartbeats.
    ///
    /// An outage (the link down or its handshake unfinished) that lasts
    /// `connect_deadline_s` is reported once, as `Fault { id: None, RobotDisconnected }`
    /// with the last cause (connection refused, no `WELCOME`, a link that keeps dropping —
    /// also when the deadline falls just after a reconnect whose handshake is still within
    /// its time): a session waiting for the arm is told instead of waiting in silence.
    pub fn handle_timeout(&mut self, now_s: f64) {
        if self.link != LinkState::Up {
            let since = *self.down_since_s.get_or_insert(now_s);
            if !self.outage_reported && now_s >= since + self.settings.connect_deadline_s {
                self.outage_reported = true;
                let waiting_s = now_s - self.last_connect_s;
                let cause = match (&self.link, &self.last_problem) {
                    // connected again a moment ago, the handshake still within its time: the
                    // outage is what broke the links before (a storm, a HELLO that timed out)
                    (LinkState::Handshake, Some(problem)) if waiting_s < self.settings.reply_timeout_s => {
                        format!("{problem} (connected again {waiting_s:.1} s ago, the handshake not answered yet)")
                    }
                    // connected, but the handshake is stuck: say on what
                    (LinkState::Handshake, _) => {
                        let pending: Vec<&str> = self.internal.iter().map(|(_, w, _)| w.keyword()).collect();
                        format!(
                            "connected, but the bridge has not answered {} (sent {:.1} s ago)",
                            if pending.is_empty() { "the handshake".to_string() } else { pending.join(", ") },
                            waiting_s
                        )
                    }
                    (_, problem) => problem.clone().unwrap_or_else(|| "no connection attempt finished".into()),
                };
                let message = format!(
                    "the robot bridge has not been reachable for {:.1} s (connect_deadline_s {} s, {} \
                     connection(s) made): {cause}",
                    now_s - since,
                    self.settings.connect_deadline_s,
                    self.stats.connections
                );
                self.events.push_back(RobotEvent::Fault { id: None, kind: FaultKind::RobotDisconnected, message });
            }
        }
        if self.link == LinkState::Down {
            return;
        }
        let silent_s = now_s - self.last_rx_s;
        // The same sum as in `poll_timeout`, so that the deadline it gives always trips.
        if now_s >= self.last_rx_s + self.settings.watchdog_s {
            return self.fail_link(
                FaultKind::Watchdog,
                LinkCause::Silence { silent_s },
                format!("bridge silent for {silent_s:.2} s (watchdog {} s)", self.settings.watchdog_s),
            );
        }
        if let Some((_, what, _)) = self.internal.iter().find(|(_, _, d)| *d <= now_s) {
            let (request, timeout_s) = (what.keyword(), self.settings.reply_timeout_s);
            let problem = format!("bridge did not answer {request} within {timeout_s} s");
            return self.fail_link(
                FaultKind::RobotFault,
                LinkCause::NoAnswer { request: request.into(), timeout_s },
                problem,
            );
        }
        if now_s >= self.next_hb_s {
            self.send(ClientMsg::Heartbeat { seq: self.hb_seq });
            self.hb_seq = self.hb_seq.wrapping_add(1);
            self.next_hb_s += self.settings.heartbeat_interval_s;
            if self.next_hb_s <= now_s {
                self.next_hb_s = now_s + self.settings.heartbeat_interval_s;
            }
        }
    }
}

pub use crate::declared_time_scale;

/// A bridge error reply as text: `bridge: CODE text`, or `bridge: CODE` when it has no text.
fn bridge_reason(code: ErrorCode, text: &str) -> String {
    if text.is_empty() { format!("bridge: {code}") } else { format!("bridge: {code} {text}") }
}

fn link_cause(e: &ProtocolError) -> LinkCause {
    match e {
        ProtocolError::Overlong { len, max } => LinkCause::OverlongLine { len_bytes: *len, max_bytes: *max },
        ProtocolError::NotPrintable { byte, .. } => LinkCause::NotText { byte: *byte },
        ProtocolError::BadField { message: "FAULT", field: "code", token, .. } => {
            LinkCause::UnknownFaultCode { code: token.clone() }
        }
        other => LinkCause::Malformed { problem: other.to_string() },
    }
}

mod thread;

pub use thread::{Expect, RobotClient};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_default_validate_and_name_the_bad_field() {
        assert_eq!(RobotSettings::default().validate(), Ok(()));
        let cases = [
            (RobotSettings { heartbeat_interval_s: 0.0, ..Default::default() }, "heartbeat_interval_s"),
            (RobotSettings { watchdog_s: f64::NAN, ..Default::default() }, "watchdog_s"),
            (RobotSettings { watchdog_s: 0.05, ..Default::default() }, "watchdog_s"),
            (RobotSettings { reply_timeout_s: -1.0, ..Default::default() }, "reply_timeout_s"),
            (RobotSettings { connect_timeout_s: f64::INFINITY, ..Default::default() }, "connect_timeout_s"),
            (RobotSettings { reconnect_interval_s: 0.0, ..Default::default() }, "reconnect_interval_s"),
            (RobotSettings { x_m: f64::NAN, ..Default::default() }, "x_m"),
        ];
        for (s, field) in cases {
            match s.validate() {
                Err(RobotError::Setting { field: f, .. }) => assert_eq!(f, field),
                other => panic!("{field}: {other:?}"),
            }
        }
    }

    #[test]
    fn settings_read_from_ron_strictly() {
        let s: RobotSettings = ron::from_str("(watchdog_s: 0.8)").unwrap();
        assert_eq!(s, RobotSettings { watchdog_s: 0.8, ..Default::default() });
        let e = ron::from_str::<RobotSettings>("(watchdog: 0.8)").unwrap_err();
        assert!(e.to_string().contains("watchdog"), "{e}");
    }

    #[test]
    fn invalid_limits_or_settings_refuse_to_make_a_core() {
        let bad = SafetyLimits { max_samples: 1, ..SafetyLimits::default() };
        assert!(matches!(ClientCore::new(bad, RobotSettings::default()), Err(RobotError::Limits(_))));
        let bad = RobotSettings { watchdog_s: 0.0, ..Default::default() };
        assert!(matches!(ClientCore::new(SafetyLimits::default(), bad), Err(RobotError::Setting { .. })));
    }

    #[test]
    fn a_client_that_could_not_start_says_why_and_refuses_commands() {
        let bad = RobotSettings { watchdog_s: 0.0, ..Default::default() };
        let c = RobotClient::spawn("127.0.0.1:1".into(), SafetyLimits::default(), bad);
        assert!(matches!(c.try_event(), Some(RobotEvent::Fault { id: None, .. })));
        c.send(&RobotCommand::Stop { id: RequestId(3) });
        match c.try_event() {
            Some(RobotEvent::Fault { id: Some(RequestId(3)), message, .. }) => {
                assert!(message.contains("watchdog_s"), "{message}")
            }
            other => panic!("{other:?}"),
        }
        assert!(c.describe().contains("not started"), "{}", c.describe());
    }
}
