//! The MT-SICS scale driver: one command in flight, per-command timeouts, late and
//! unsolicited replies discarded, and a threaded client that carries the session's
//! [`ScaleCommand`]s to a scale and hands back [`ScaleEvent`]s.
//!
//! * [`ScaleDriver`] — synchronous, over any `Read + Write` link whose reads give up after
//!   a short timeout (`TimedOut`/`WouldBlock` mean "no data yet"). Before every command it
//!   drains what the link already holds, so a reply that arrives after its command timed
//!   out is discarded and can never be taken as the answer to the next one. It tracks the
//!   tare: `@` (sent when identifying) clears the scale's tare memory, and a power-up
//!   banner (`I4 A "…"` nobody asked for) means the scale restarted; until the next tare,
//!   [`ScaleDriver::read`] refuses, because the reading would include the glass.
//! * [`ScaleClient`] — a worker thread owning a driver: connects (and reconnects every
//!   `reconnect_interval_s`), identifies, then executes commands one at a time.
//!
//! What it does not do: it never retries a command on its own (a retried tare or reading
//! is the session's decision), never converts units other than g/kg/mg, and does not
//! support MT-SICS streaming (`SIR`) or multi-line replies. MT-SICS replies carry no
//! request id: a late reply that arrives only after the *next* command of the same kind
//! was sent cannot be told from its answer; the drain before each command makes that
//! window as small as the link allows.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pourlab::session::protocol::{ReadMode, ScaleCommand, ScaleEvent};
use serde::{Deserialize, Serialize};

use crate::link::{self, Endpoint, Link};
use crate::mtsics::{self, LineError, LineReader, Reply, ReplyError, Request};

/// Longest time the drain before a command keeps reading a link that does not go quiet
/// (s); the command is then sent anyway.
pub const DRAIN_LIMIT_S: f64 = 0.5;

/// Timeouts of the scale driver (s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScaleSettings {
    /// Wait for the reply to `S` (a stable weight can take seconds).
    pub stable_timeout_s: f64,
    /// Wait for the reply to `SI`.
    pub immediate_timeout_s: f64,
    /// Wait for the reply to `T` and `Z`.
    pub tare_timeout_s: f64,
    /// Wait for the replies to `@` and `I2`.
    pub identify_timeout_s: f64,
    /// Pause between connection attempts.
    pub reconnect_interval_s: f64,
    /// The link's read timeout: how long one read waits for data. It is also the quiet
    /// period that ends the drain before a command, and how soon the client notices a
    /// stop.
    pub poll_read_timeout_s: f64,
}

impl Default for ScaleSettings {
    fn default() -> Self {
        Self {
            stable_timeout_s: 10.0,
            immediate_timeout_s: 2.0,
            tare_timeout_s: 5.0,
            identify_timeout_s: 3.0,
            reconnect_interval_s: 1.0,
            poll_read_timeout_s: 0.02,
        }
    }
}

/// A scale setting out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scale setting `{field}` = {value}: must be a finite number of seconds > 0")]
pub struct ScaleSettingsError {
    /// The field.
    pub field: &'static str,
    /// Its value.
    pub value: f64,
}

impl ScaleSettings {
    /// Checks that every timeout is finite and positive; the error names the field.
    pub fn validate(&self) -> Result<(), ScaleSettingsError> {
        for (field, value) in [
            ("stable_timeout_s", self.stable_timeout_s),
            ("immediate_timeout_s", self.immediate_timeout_s),
            ("tare_timeout_s", self.tare_timeout_s),
            ("identify_timeout_s", self.identify_timeout_s),
            ("reconnect_interval_s", self.reconnect_interval_s),
            ("poll_read_timeout_s", self.poll_read_timeout_s),
        ] {
            // the upper bound keeps every conversion to a Duration exact and panic-free
            if !(value.is_finite() && value > 0.0 && value < 1e9) {
                return Err(ScaleSettingsError { field, value });
            }
        }
        Ok(())
    }

    fn timeout_s(&self, request: Request) -> f64 {
        match request {
            Request::Reset | Request::Identify => self.identify_timeout_s,
            Request::Stable => self.stable_timeout_s,
            Request::Immediate => self.immediate_timeout_s,
            Request::Zero | Request::Tare => self.tare_timeout_s,
        }
    }
}

/// A weight read from the scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weight {
    /// Net weight (g).
    pub grams: f64,
    /// The scale reported it stable.
    pub stable: bool,
}

/// What the driver knows about the scale's tare.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TareState {
    /// No tare (or zero) since the link was opened or the scale was reset with `@`.
    NotTared,
    /// Tared (or zeroed) and no restart seen since.
    Tared,
    /// The scale sent its power-up banner since the tare: the tare is gone.
    Lost,
}

/// Why a scale command failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScaleError {
    /// No reply in time. A late reply is discarded before the next command.
    #[error("no reply to `{command}` within {after_s} s")]
    Timeout {
        /// The command.
        command: String,
        /// The timeout (s).
        after_s: f64,
    },
    /// `<cmd> I`.
    #[error("`{command} I`: no stable weight in time, or the scale is busy")]
    Busy {
        /// The reply's command token.
        command: String,
    },
    /// `<cmd> +`.
    #[error("`{command} +`: overload — the load is over the scale's range")]
    Overload {
        /// The reply's command token.
        command: String,
    },
    /// `<cmd> -`.
    #[error("`{command} -`: underload — below the scale's range (is the pan in place?)")]
    Underload {
        /// The reply's command token.
        command: String,
    },
    /// `ES`, `ET`, `EL` or a hardware error (`S S Error 10b`).
    #[error("the scale answered `{reply}` to `{command}`: {meaning}")]
    Device {
        /// The command.
        command: String,
        /// The reply line.
        reply: String,
        /// What it means.
        meaning: String,
    },
    /// A weight in a unit other than g, kg or mg (or none): refused.
    #[error("{0}")]
    Unit(ReplyError),
    /// A reply that cannot be read (garbled, non-ASCII, overlong, unknown status).
    #[error("unreadable reply `{line}`: {reason}")]
    Malformed {
        /// The line (non-printable bytes escaped).
        line: String,
        /// What is wrong.
        reason: String,
    },
    /// The scale restarted since the tare.
    #[error("the scale restarted since the tare; the reading would include the glass — tare again or enter the value")]
    TareLost,
    /// No tare since the scale was reset.
    #[error(
        "the scale has not been tared since it was reset (`@` on connecting clears its tare); the reading would include the glass — tare first or enter the value"
    )]
    NotTared,
    /// The link reached its end (the scale or the network closed it).
    #[error("the scale closed the connection")]
    Disconnected,
    /// The link failed.
    #[error("scale link error: {0}")]
    Io(String),
    /// The driver was told to stop while waiting.
    #[error("the scale command was cancelled (the driver is stopping)")]
    Cancelled,
    /// The driver's settings are invalid.
    #[error("{0}")]
    Settings(ScaleSettingsError),
}

impl ScaleError {
    /// True when the link is gone (the client reconnects).
    pub fn is_link_lost(&self) -> bool {
        matches!(self, Self::Disconnected | Self::Io(_))
    }
}

/// Counters of the driver.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ScaleStats {
    /// Lines read that answered no command in flight (unsolicited, late, duplicated,
    /// unreadable ones that were not a reply).
    pub discarded: usize,
    /// The last discarded line (escaped).
    pub last_discarded: Option<String>,
    /// Commands that timed out.
    pub timeouts: usize,
    /// Power-up banners seen (scale restarts).
    pub restarts: usize,
}

/// What one read of the link gave.
enum Polled {
    Line(Result<String, LineError>),
    /// Bytes, but no complete line yet.
    Partial,
    /// No data within the link's read timeout.
    Quiet,
}

/// The synchronous MT-SICS driver over a link. One command in flight.
pub struct ScaleDriver<L: Read + Write> {
    link: L,
    settings: ScaleSettings,
    reader: LineReader,
    lines: VecDeque<Result<String, LineError>>,
    tare: TareState,
    stats: ScaleStats,
    cancel: Option<Arc<AtomicBool>>,
    /// Set while a `@` is in flight: its `I4` reply is no restart banner.
    resetting: bool,
}

impl<L: Read + Write> ScaleDriver<L> {
    /// A driver on `link`. The link's reads must return within about
    /// `settings.poll_read_timeout_s` when no data comes (`TimedOut` or `WouldBlock`).
    pub fn new(link: L, settings: ScaleSettings) -> Self {
        Self {
            link,
            settings,
            reader: LineReader::new(),
            lines: VecDeque::new(),
            tare: TareState::NotTared,
            stats: ScaleStats::default(),
            cancel: None,
            resetting: false,
        }
    }

    /// Makes every wait end with [`ScaleError::Cancelled`] once `flag` is set.
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// The settings.
    pub fn settings(&self) -> &ScaleSettings {
        &self.settings
    }

    /// The link (tests inject bytes through it).
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The link back.
    pub fn into_inner(self) -> L {
        self.link
    }

    /// The counters.
    pub fn stats(&self) -> &ScaleStats {
        &self.stats
    }

    /// Lines discarded so far.
    pub fn discarded(&self) -> usize {
        self.stats.discarded
    }

    /// What the driver knows about the tare.
    pub fn tare_state(&self) -> TareState {
        self.tare
    }

    /// Resets the scale (`@`, which also clears its tare) and asks its type (`I2`).
    /// Returns a description such as `MT-SICS scale SN 0123456789 (XS205 220 g)`; when
    /// `I2` fails (some models lack it) the description keeps the serial number alone.
    pub fn identify(&mut self) -> Result<String, ScaleError> {
        self.resetting = true;
        let answer = self.command(Request::Reset);
        self.resetting = false;
        let (line, reply) = answer?;
        let Reply::Identity { serial } = reply else {
            return Err(unexpected(Request::Reset, &line, reply));
        };
        self.tare = TareState::NotTared;
        let mut description = format!("MT-SICS scale SN {serial}");
        match self.command(Request::Identify) {
            Ok((_, Reply::Type { text })) => description.push_str(&format!(" ({})", text.trim())),
            Ok(_) => {}
            Err(e @ (ScaleError::Disconnected | ScaleError::Io(_) | ScaleError::Cancelled)) => return Err(e),
            Err(_) => {}
        }
        Ok(description)
    }

    /// Tares (`T`); returns the tare weight (g).
    pub fn tare(&mut self) -> Result<f64, ScaleError> {
        match self.command(Request::Tare) {
            Ok((_, Reply::Tared { grams })) => {
                self.tare = TareState::Tared;
                Ok(grams)
            }
            Ok((line, reply)) => Err(unexpected(Request::Tare, &line, reply)),
            Err(e) => {
                if matches!(e, ScaleError::Timeout { .. }) {
                    // a late `T S` may still come: what the scale's tare is now is unknown
                    self.tare = TareState::NotTared;
                }
                Err(e)
            }
        }
    }

    /// Sets zero (`Z`). A zero is a reference like a tare.
    pub fn zero(&mut self) -> Result<(), ScaleError> {
        match self.command(Request::Zero) {
            Ok((_, Reply::Zeroed)) => {
                self.tare = TareState::Tared;
                Ok(())
            }
            Ok((line, reply)) => Err(unexpected(Request::Zero, &line, reply)),
            Err(e) => {
                if matches!(e, ScaleError::Timeout { .. }) {
                    self.tare = TareState::NotTared;
                }
                Err(e)
            }
        }
    }

    /// Reads the net weight: `S` (stable) or `SI` (immediate, `S D` means not stable).
    /// Refused with [`ScaleError::NotTared`] or [`ScaleError::TareLost`] when the scale
    /// has no valid tare.
    pub fn read(&mut self, mode: ReadMode) -> Result<Weight, ScaleError> {
        let request = match mode {
            ReadMode::Stable => Request::Stable,
            ReadMode::Immediate => Request::Immediate,
        };
        let (line, reply) = self.command(request)?;
        let Reply::Weight { stable, grams } = reply else {
            return Err(unexpected(request, &line, reply));
        };
        // checked after the reply: a restart banner just before it counts
        match self.tare {
            TareState::Tared => Ok(Weight { grams, stable }),
            TareState::NotTared => Err(ScaleError::NotTared),
            TareState::Lost => Err(ScaleError::TareLost),
        }
    }

    /// Reads what the link holds without sending anything (discarding it, noticing a
    /// restart banner or the end of the link). Blocks for at most one link read timeout.
    pub fn idle(&mut self) -> Result<(), ScaleError> {
        self.check_cancel()?;
        loop {
            match self.poll()? {
                Polled::Line(line) => self.discard(line),
                Polled::Partial => {}
                Polled::Quiet => return Ok(()),
            }
            if self.lines.is_empty() {
                return Ok(());
            }
        }
    }

    fn check_cancel(&self) -> Result<(), ScaleError> {
        match &self.cancel {
            Some(flag) if flag.load(Ordering::Relaxed) => Err(ScaleError::Cancelled),
            _ => Ok(()),
        }
    }

    /// One line from the buffer, or one read of the link.
    fn poll(&mut self) -> Result<Polled, ScaleError> {
        if let Some(line) = self.lines.pop_front() {
            return Ok(Polled::Line(line));
        }
        let mut buf = [0u8; 512];
        match self.link.read(&mut buf) {
            Ok(0) => Err(ScaleError::Disconnected),
            Ok(n) => {
                self.lines.extend(self.reader.push(&buf[..n]));
                Ok(self.lines.pop_front().map_or(Polled::Partial, Polled::Line))
            }
            Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => Ok(Polled::Quiet),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => Ok(Polled::Partial),
            Err(e) => Err(ScaleError::Io(e.to_string())),
        }
    }

    /// A line that answers nothing in flight: counted, and checked for a restart banner.
    fn discard(&mut self, line: Result<String, LineError>) {
        let text = match line {
            Ok(line) => {
                if !self.resetting && matches!(mtsics::parse_reply(&line), Ok(Reply::Identity { .. })) {
                    self.tare = TareState::Lost;
                    self.stats.restarts += 1;
                }
                line
            }
            Err(e) => e.text().to_string(),
        };
        self.discard_text(text);
    }

    fn discard_text(&mut self, text: String) {
        self.stats.discarded += 1;
        self.stats.last_discarded = Some(text);
    }

    /// Discards what the link holds until it stays quiet for one read timeout (at most
    /// [`DRAIN_LIMIT_S`]); a partial line left at the limit is discarded too.
    fn drain(&mut self) -> Result<(), ScaleError> {
        let start = Instant::now();
        loop {
            self.check_cancel()?;
            match self.poll()? {
                Polled::Line(line) => self.discard(line),
                Polled::Partial => {}
                Polled::Quiet if !self.reader.has_partial() => return Ok(()),
                Polled::Quiet => {}
            }
            if start.elapsed().as_secs_f64() > DRAIN_LIMIT_S {
                // whatever is still pending is discarded with the partial line
                for line in std::mem::take(&mut self.lines) {
                    self.discard(line);
                }
                if self.reader.has_partial() {
                    self.reader.clear();
                    self.discard_text("(a partial line left at the end of the drain)".into());
                }
                return Ok(());
            }
        }
    }

    fn write_all(&mut self, request: Request, timeout_s: f64, start: Instant) -> Result<(), ScaleError> {
        let mut rest = request.encode();
        let timeout = || ScaleError::Timeout { command: request.name().into(), after_s: timeout_s };
        while !rest.is_empty() {
            self.check_cancel()?;
            match self.link.write(rest) {
                Ok(0) => return Err(ScaleError::Disconnected),
                Ok(n) => rest = &rest[n.min(rest.len())..],
                Err(e) if is_retry(&e) => {
                    if start.elapsed().as_secs_f64() >= timeout_s {
                        self.stats.timeouts += 1;
                        return Err(timeout());
                    }
                }
                Err(e) => return Err(ScaleError::Io(e.to_string())),
            }
        }
        loop {
            match self.link.flush() {
                Ok(()) => return Ok(()),
                Err(e) if is_retry(&e) && start.elapsed().as_secs_f64() < timeout_s => self.check_cancel()?,
                Err(e) if is_retry(&e) => {
                    self.stats.timeouts += 1;
                    return Err(timeout());
                }
                Err(e) => return Err(ScaleError::Io(e.to_string())),
            }
        }
    }

    /// Drains, sends `request`, and waits for the first line that answers it.
    fn command(&mut self, request: Request) -> Result<(String, Reply), ScaleError> {
        self.settings.validate().map_err(ScaleError::Settings)?;
        self.drain()?;
        let timeout_s = self.settings.timeout_s(request);
        let start = Instant::now();
        self.write_all(request, timeout_s, start)?;
        loop {
            self.check_cancel()?;
            if start.elapsed().as_secs_f64() >= timeout_s {
                self.stats.timeouts += 1;
                return Err(ScaleError::Timeout { command: request.name().into(), after_s: timeout_s });
            }
            let line = match self.poll()? {
                Polled::Quiet | Polled::Partial => continue,
                Polled::Line(line) => line,
            };
            let line = match line {
                Ok(line) => line,
                Err(e) => {
                    if request.accepts(first_token(e.text())) {
                        return Err(ScaleError::Malformed { line: e.text().to_string(), reason: e.to_string() });
                    }
                    self.discard(Err(e));
                    continue;
                }
            };
            if !request.accepts(first_token(&line)) {
                self.discard(Ok(line));
                continue;
            }
            match mtsics::parse_reply(&line) {
                // `S` never answers `S D`: a stray streamed or immediate value
                Ok(Reply::Weight { stable: false, .. }) if request == Request::Stable => self.discard(Ok(line)),
                Ok(reply) => return Ok((line, reply)),
                Err(e @ ReplyError::Unit { .. }) => return Err(ScaleError::Unit(e)),
                Err(e) => {
                    let reason = match &e {
                        ReplyError::Malformed { reason, .. } => reason.clone(),
                        other => other.to_string(),
                    };
                    return Err(ScaleError::Malformed { line, reason });
                }
            }
        }
    }
}

fn is_retry(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}

fn first_token(line: &str) -> &str {
    line.split_whitespace().next().unwrap_or("")
}

/// The error for a reply that is not the success reply of `request`.
fn unexpected(request: Request, line: &str, reply: Reply) -> ScaleError {
    let command = request.name().to_string();
    let device =
        |meaning: &str| ScaleError::Device { command: command.clone(), reply: line.into(), meaning: meaning.into() };
    match reply {
        Reply::Busy { command } => ScaleError::Busy { command },
        Reply::Overload { command } => ScaleError::Overload { command },
        Reply::Underload { command } => ScaleError::Underload { command },
        Reply::SyntaxError => device("syntax error — the scale did not understand the command"),
        Reply::TransmissionError => {
            device("transmission error — the scale received garbled bytes (check baud and parity)")
        }
        Reply::LogicError => device("logic error — the scale cannot carry out the command now"),
        Reply::HardwareError { code, .. } => device(&format!("hardware error {code} — see the scale's manual")),
        other => {
            ScaleError::Malformed { line: line.into(), reason: format!("not an answer to `{command}` ({other:?})") }
        }
    }
}

/// Opens a link for the client's worker.
pub type Opener = Box<dyn FnMut() -> io::Result<Box<dyn Link>> + Send>;

struct Shared {
    stop: Arc<AtomicBool>,
    state: Mutex<String>,
}

impl Shared {
    fn set_state(&self, s: String) {
        match self.state.lock() {
            Ok(mut g) => *g = s,
            Err(p) => *p.into_inner() = s,
        }
    }

    fn state(&self) -> String {
        match self.state.lock() {
            Ok(g) => g.clone(),
            Err(p) => p.into_inner().clone(),
        }
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// The threaded scale client: a worker thread owns the link and a [`ScaleDriver`],
/// executes [`ScaleCommand`]s one at a time and reports [`ScaleEvent`]s.
///
/// It connects (retrying every `reconnect_interval_s`), identifies, and reports
/// `Connected`; when the link is lost it reports `Disconnected` once and reconnects. A
/// command that arrives while not connected is answered with `Error { "scale not
/// connected" }`. Dropping the client stops and joins the worker.
pub struct ScaleClient {
    commands: Sender<ScaleCommand>,
    events: Receiver<ScaleEvent>,
    events_tx: Sender<ScaleEvent>,
    shared: Arc<Shared>,
    description: String,
    worker: Option<JoinHandle<()>>,
}

impl ScaleClient {
    /// A client of the scale at `endpoint`.
    pub fn spawn(endpoint: Endpoint, settings: ScaleSettings) -> ScaleClient {
        let description = endpoint.to_string();
        let opener: Opener = Box::new(move || {
            let timeout = Duration::try_from_secs_f64(settings.poll_read_timeout_s).map_err(|e| {
                io::Error::new(
                    io::ErrorKind::InvalidInput,
                    format!("poll_read_timeout_s {}: {e}", settings.poll_read_timeout_s),
                )
            })?;
            link::open(&endpoint, timeout)
        });
        Self::spawn_with(opener, description, settings)
    }

    /// A client whose worker opens its links with `opener` (tests); `description` names
    /// the scale in [`ScaleClient::describe`].
    pub fn spawn_with(opener: Opener, description: String, settings: ScaleSettings) -> ScaleClient {
        let (commands, commands_rx) = mpsc::channel();
        let (events_tx, events) = mpsc::channel();
        let shared = Arc::new(Shared { stop: Arc::new(AtomicBool::new(false)), state: Mutex::new("starting".into()) });
        let worker_shared = Arc::clone(&shared);
        let worker_events = events_tx.clone();
        let spawned = std::thread::Builder::new().name("pourlab-scale".into()).spawn(move || {
            Worker { opener, settings, commands: commands_rx, events: worker_events, shared: worker_shared }.run()
        });
        let worker = match spawned {
            Ok(handle) => Some(handle),
            Err(e) => {
                shared.set_state(format!("worker thread could not start: {e}"));
                None
            }
        };
        ScaleClient { commands, events, events_tx, shared, description, worker }
    }

    /// Queues `cmd`; its reply comes as an event.
    pub fn send(&self, cmd: &ScaleCommand) {
        if self.commands.send(cmd.clone()).is_err() || self.worker.is_none() {
            let id = match cmd {
                ScaleCommand::Tare { id } | ScaleCommand::Read { id, .. } => *id,
            };
            let message = format!("scale worker stopped ({})", self.shared.state());
            let _ = self.events_tx.send(ScaleEvent::Error { id, message });
        }
    }

    /// The next event, if one is waiting.
    pub fn try_event(&self) -> Option<ScaleEvent> {
        self.events.try_recv().ok()
    }

    /// The next event, waiting up to `timeout`.
    pub fn recv_event_timeout(&self, timeout: Duration) -> Option<ScaleEvent> {
        self.events.recv_timeout(timeout).ok()
    }

    /// The endpoint and the connection state, e.g.
    /// `MT-SICS scale at tcp://127.0.0.1:4001: connected — MT-SICS scale SN 0123456789`.
    pub fn describe(&self) -> String {
        format!("MT-SICS scale at {}: {}", self.description, self.shared.state())
    }
}

impl Drop for ScaleClient {
    fn drop(&mut self) {
        self.shared.stop.store(true, Ordering::Relaxed);
        if let Some(worker) = self.worker.take() {
            let _ = worker.join();
        }
    }
}

struct Worker {
    opener: Opener,
    settings: ScaleSettings,
    commands: Receiver<ScaleCommand>,
    events: Sender<ScaleEvent>,
    shared: Arc<Shared>,
}

/// How a connected stretch ended.
enum Ended {
    LinkLost,
    Stop,
}

impl Worker {
    fn emit(&self, event: ScaleEvent) {
        // the client owns the receiver; if it is gone the stop flag is set too
        let _ = self.events.send(event);
    }

    fn run(mut self) {
        if let Err(e) = self.settings.validate() {
            self.shared.set_state(format!("not started: {e}"));
            self.refuse_until(None, &format!("scale settings are invalid: {e}"));
            return;
        }
        let interval = Duration::from_secs_f64(self.settings.reconnect_interval_s);
        while !self.shared.stopped() {
            self.shared.set_state("connecting".into());
            let link = match (self.opener)() {
                Ok(link) => link,
                Err(e) => {
                    self.shared.set_state(format!("not connected: {e} (retrying every {} s)", interval.as_secs_f64()));
                    if !self.refuse_until(Some(Instant::now() + interval), "scale not connected") {
                        return;
                    }
                    continue;
                }
            };
            let mut driver = ScaleDriver::new(link, self.settings).with_cancel(Arc::clone(&self.shared.stop));
            match driver.identify() {
                Ok(device) => {
                    self.shared.set_state(format!("connected — {device}"));
                    self.emit(ScaleEvent::Connected { device: device.clone() });
                    match self.serve(&mut driver, &device) {
                        Ended::Stop => return,
                        Ended::LinkLost => self.emit(ScaleEvent::Disconnected),
                    }
                }
                Err(ScaleError::Cancelled) => return,
                Err(e) => {
                    self.shared.set_state(format!("not connected: identifying failed: {e}"));
                    drop(driver);
                    if !self.refuse_until(Some(Instant::now() + interval), "scale not connected") {
                        return;
                    }
                }
            }
        }
    }

    /// Answers commands with `message` until `until` (or forever); false when told to
    /// stop.
    fn refuse_until(&self, until: Option<Instant>, message: &str) -> bool {
        let poll = Duration::from_secs_f64(self.settings.poll_read_timeout_s);
        loop {
            if self.shared.stopped() {
                return false;
            }
            if until.is_some_and(|t| Instant::now() >= t) {
                return true;
            }
            match self.commands.recv_timeout(poll) {
                Ok(cmd) => {
                    let id = match cmd {
                        ScaleCommand::Tare { id } | ScaleCommand::Read { id, .. } => id,
                    };
                    self.emit(ScaleEvent::Error { id, message: message.to_string() });
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return false,
            }
        }
    }

    fn serve(&self, driver: &mut ScaleDriver<Box<dyn Link>>, device: &str) -> Ended {
        loop {
            if self.shared.stopped() {
                return Ended::Stop;
            }
            let cmd = match self.commands.try_recv() {
                Ok(cmd) => cmd,
                Err(TryRecvError::Empty) => match driver.idle() {
                    Ok(()) => continue,
                    Err(ScaleError::Cancelled) => return Ended::Stop,
                    Err(e) => {
                        self.shared.set_state(format!("connection lost: {e}"));
                        return Ended::LinkLost;
                    }
                },
                Err(TryRecvError::Disconnected) => return Ended::Stop,
            };
            let (id, event) = match cmd {
                ScaleCommand::Tare { id } => (id, driver.tare().map(|tare_g| ScaleEvent::Tared { id, tare_g })),
                ScaleCommand::Read { id, mode } => {
                    (id, driver.read(mode).map(|w| ScaleEvent::Reading { id, grams: w.grams, stable: w.stable, mode }))
                }
            };
            let event = match event {
                Ok(event) => event,
                Err(ScaleError::Cancelled) => return Ended::Stop,
                Err(e) if e.is_link_lost() => {
                    self.shared.set_state(format!("connection lost: {e}"));
                    return Ended::LinkLost;
                }
                Err(ScaleError::Timeout { .. }) => ScaleEvent::Timeout { id },
                Err(ScaleError::Overload { .. }) => ScaleEvent::OutOfRange { id, overload: true },
                Err(ScaleError::Underload { .. }) => ScaleEvent::OutOfRange { id, overload: false },
                Err(e) => ScaleEvent::Error { id, message: e.to_string() },
            };
            self.emit(event);
            let stats = driver.stats();
            if stats.discarded > 0 || stats.timeouts > 0 {
                self.shared.set_state(format!(
                    "connected — {device}; {} timeouts, {} stray lines discarded (last `{}`)",
                    stats.timeouts,
                    stats.discarded,
                    stats.last_discarded.as_deref().unwrap_or("")
                ));
            }
        }
    }
}
