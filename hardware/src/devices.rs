//! The device set a runner drives: the core's in-process simulators ([`SimDevices`]) or
//! the real drivers ([`HardwareDevices`]).

use pourlab::session::protocol::{Command, Event};
use pourlab::session::safety::SafetyLimits;
use pourlab::session::sim::SimDevices;

use crate::config::{HardwareConfig, LimitRow, limit_table};
use crate::link::Endpoint;
use crate::robot::{Expect, RobotClient};
use crate::scale::ScaleClient;

/// Where a device's link is, as its driver last published it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LinkPhase {
    /// The driver was not started (before the session connects, or invalid settings).
    NotStarted,
    /// Opening the link or in its handshake (identifying the scale).
    Connecting,
    /// Up: the device is reported connected to the session.
    Up,
    /// Down: waiting to reconnect.
    Down,
    /// The driver stopped (its thread failed, or it refuses the device for good).
    Stopped,
}

impl std::fmt::Display for LinkPhase {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::NotStarted => "not started",
            Self::Connecting => "connecting",
            Self::Up => "connected",
            Self::Down => "not connected",
            Self::Stopped => "stopped",
        })
    }
}

/// One device's report: its link phase (typed, for anyone who branches) and its driver's
/// words (endpoint, counters, last problem) for people.
#[derive(Debug, Clone, PartialEq)]
pub struct DeviceReport {
    /// Which device: `"robot"` or `"scale"`, the key [`DevicesStatus::phase`] looks up.
    pub device: &'static str,
    /// The link's phase as the driver last published it; [`LinkPhase::NotStarted`] before connect.
    pub phase: LinkPhase,
    /// The driver's `describe` text (endpoint, counters, last problem), or the endpoint with
    /// "(not started)" before connect.
    pub text: String,
}

/// What the devices report about themselves, as of a snapshot.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DevicesStatus {
    /// One report per device driver; empty for the in-process simulators.
    pub reports: Vec<DeviceReport>,
    /// A description when there are no drivers (the in-process simulators).
    pub note: String,
}

impl DevicesStatus {
    /// The phase of `device`'s link, if it has a driver.
    pub fn phase(&self, device: &str) -> Option<LinkPhase> {
        self.reports.iter().find(|r| r.device == device).map(|r| r.phase)
    }
}

impl std::fmt::Display for DevicesStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.reports.is_empty() {
            return f.write_str(&self.note);
        }
        let texts: Vec<&str> = self.reports.iter().map(|r| r.text.as_str()).collect();
        f.write_str(&texts.join("; "))
    }
}

/// A robot and a scale as the runner sees them: commands in, events out, in session time.
///
/// Drivers of real devices do their I/O on their own threads and hand finished replies to
/// `poll_event`; they return `None` from `next_event_s` and the runner polls them every
/// [`POLL_INTERVAL_S`](crate::runner::POLL_INTERVAL_S). Simulated devices know when their
/// next event is due, so a runner can sleep until then (or jump there, as fast as
/// possible).
pub trait Devices: Send {
    /// Connects at session time `now_s`; the devices then report `Connected` (and the arm
    /// `Ready`) through `poll_event`.
    fn connect(&mut self, now_s: f64);
    /// Carries out a robot or scale command at session time `now_s` (others are ignored).
    fn execute(&mut self, command: &Command, now_s: f64);
    /// The next event that is due at `now_s`, if any.
    fn poll_event(&mut self, now_s: f64) -> Option<Event>;
    /// When the next event will be due, if the devices know (simulators).
    fn next_event_s(&self) -> Option<f64>;
    /// A short description for logs and the hardware panel.
    fn describe(&self) -> String;
    /// The drivers' typed reports (the in-process simulators: none, only a note).
    fn status(&self) -> DevicesStatus {
        DevicesStatus { reports: Vec::new(), note: self.describe() }
    }
    /// The safety limits of every layer against `session` (the session's gate), field by
    /// field: empty for devices without limits of their own (the in-process simulators).
    fn limit_table(&self, _session: &SafetyLimits) -> Vec<LimitRow> {
        Vec::new()
    }
}

impl Devices for SimDevices {
    fn connect(&mut self, now_s: f64) {
        SimDevices::connect(self, now_s);
    }

    fn execute(&mut self, command: &Command, now_s: f64) {
        self.handle(command, now_s);
    }

    fn poll_event(&mut self, now_s: f64) -> Option<Event> {
        match self.next_time() {
            Some(t) if t <= now_s => self.pop().map(|(_, e)| e),
            _ => None,
        }
    }

    fn next_event_s(&self) -> Option<f64> {
        self.next_time()
    }

    fn describe(&self) -> String {
        "simulated PA-10 and MT-SICS scale (in-process)".into()
    }
}

/// The real devices: the MT-SICS scale driver and the PA-10 bridge client, each on its own
/// thread, started when the session connects.
///
/// Their replies are polled (`next_event_s` is `None`); every event keeps the request id
/// the device echoed. Connection losses come as `Disconnected` and reconnects as
/// `Connected`, so the session records both.
pub struct HardwareDevices {
    scale_endpoint: Endpoint,
    robot_addr: String,
    config: HardwareConfig,
    expect: Expect,
    scale: Option<ScaleClient>,
    robot: Option<RobotClient>,
}

/// A device URL that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DeviceUrlError {
    /// The scale URL does not parse as a `tcp://` or `serial://` endpoint.
    #[error("--scale {url}: {problem}")]
    Scale {
        /// The scale URL exactly as passed to [`HardwareDevices::new`].
        url: String,
        /// The endpoint parser's error message.
        problem: String,
    },
    /// The robot URL does not parse as an endpoint, or names a serial port (the bridge is TCP).
    #[error("--robot {url}: {problem}")]
    Robot {
        /// The robot URL exactly as passed to [`HardwareDevices::new`].
        url: String,
        /// The endpoint parser's error message, or that the bridge needs `tcp://HOST:PORT`.
        problem: String,
    },
}

impl HardwareDevices {
    /// Devices at `scale_url` (`tcp://HOST:PORT` or `serial:///dev/ttyX?baud=9600`) and
    /// `robot_url` (`tcp://HOST:PORT`), with the limits and settings of `config`. Nothing
    /// is opened before [`Devices::connect`].
    pub fn new(scale_url: &str, robot_url: &str, config: HardwareConfig) -> Result<Self, DeviceUrlError> {
        let scale_endpoint: Endpoint = scale_url.parse().map_err(|e: crate::link::EndpointError| {
            DeviceUrlError::Scale { url: scale_url.into(), problem: e.to_string() }
        })?;
        let robot_addr = match robot_url.parse::<Endpoint>() {
            Ok(Endpoint::Tcp { addr }) => addr,
            Ok(Endpoint::Serial { .. }) => {
                return Err(DeviceUrlError::Robot {
                    url: robot_url.into(),
                    problem: "the robot bridge speaks TCP: use tcp://HOST:PORT".into(),
                });
            }
            Err(e) => return Err(DeviceUrlError::Robot { url: robot_url.into(), problem: e.to_string() }),
        };
        Ok(Self { scale_endpoint, robot_addr, config, expect: Expect::default(), scale: None, robot: None })
    }

    /// Checks at connect that the bridge and the scale run at `time_scale` (session seconds
    /// per wall second, the runner's pace): a bridge whose `WELCOME` or a scale whose `I2`
    /// declares another time scale (a real device declares none: 1) is refused with both
    /// numbers, so that the session's deadlines and the devices run on one clock. The scale
    /// driver's timeouts are then in session seconds.
    pub fn expecting_time_scale(mut self, time_scale: f64) -> Self {
        self.expect.time_scale = Some(time_scale);
        self
    }

    /// Checks at connect that the bridge's `LIMITS` are not tighter than `session` (the
    /// session's gate) in any field; a bridge that is is refused, naming every such field
    /// with each layer's number.
    pub fn expecting_session_limits(mut self, session: SafetyLimits) -> Self {
        self.expect.session_limits = Some(session);
        self
    }

    /// The hardware config in force.
    pub fn config(&self) -> &HardwareConfig {
        &self.config
    }
}

impl Devices for HardwareDevices {
    fn connect(&mut self, _now_s: f64) {
        if self.scale.is_none() {
            let (endpoint, settings) = (self.scale_endpoint.clone(), self.config.scale);
            self.scale = Some(match self.expect.time_scale {
                Some(t) => ScaleClient::spawn_expecting(endpoint, settings, t),
                None => ScaleClient::spawn(endpoint, settings),
            });
        }
        if self.robot.is_none() {
            self.robot = Some(RobotClient::spawn_expecting(
                self.robot_addr.clone(),
                self.config.limits.clone(),
                self.config.robot.clone(),
                self.expect.clone(),
            ));
        }
    }

    fn execute(&mut self, command: &Command, _now_s: f64) {
        match command {
            Command::Robot(c) => {
                if let Some(r) = &self.robot {
                    r.send(c);
                }
            }
            Command::Scale(c) => {
                if let Some(s) = &self.scale {
                    s.send(c);
                }
            }
            Command::Operator(_) | Command::Notice(_) => {}
        }
    }

    fn poll_event(&mut self, _now_s: f64) -> Option<Event> {
        if let Some(e) = self.robot.as_ref().and_then(RobotClient::try_event) {
            return Some(Event::Robot(e));
        }
        self.scale.as_ref().and_then(ScaleClient::try_event).map(Event::Scale)
    }

    fn next_event_s(&self) -> Option<f64> {
        None
    }

    fn limit_table(&self, session: &SafetyLimits) -> Vec<LimitRow> {
        let bridge = self.robot.as_ref().and_then(RobotClient::bridge_limits);
        limit_table(session, &self.config.limits, bridge.as_ref())
    }

    fn status(&self) -> DevicesStatus {
        let robot = match &self.robot {
            Some(r) => DeviceReport { device: "robot", phase: r.phase(), text: r.describe() },
            None => DeviceReport {
                device: "robot",
                phase: LinkPhase::NotStarted,
                text: format!("bridge tcp://{} (not started)", self.robot_addr),
            },
        };
        let scale = match &self.scale {
            Some(s) => DeviceReport { device: "scale", phase: s.phase(), text: s.describe() },
            None => DeviceReport {
                device: "scale",
                phase: LinkPhase::NotStarted,
                text: format!("scale {} (not started)", self.scale_endpoint),
            },
        };
        DevicesStatus { reports: vec![robot, scale], note: String::new() }
    }

    fn describe(&self) -> String {
        let robot = self
            .robot
            .as_ref()
            .map_or_else(|| format!("bridge tcp://{} (not started)", self.robot_addr), RobotClient::describe);
        let scale = self
            .scale
            .as_ref()
            .map_or_else(|| format!("scale {} (not started)", self.scale_endpoint), ScaleClient::describe);
        format!("{robot}; {scale}")
    }
}
