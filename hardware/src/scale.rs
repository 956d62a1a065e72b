//! The MT-SICS scale driver: a sans-IO core, [`ScaleCore`], that turns the session's
//! [`ScaleCommand`]s into MT-SICS command lines and the scale's bytes into [`ScaleEvent`]s,
//! a thin threaded shell, [`ScaleClient`], that carries it over a serial port or TCP and
//! reconnects, and a thin blocking wrapper, [`ScaleDriver`], for callers that want one
//! call per command (benchmarks, scripts).
//!
//! ## What the core does
//!
//! * **Identifies on connect**: `@` (reset: the scale cancels whatever it was doing and
//!   clears its tare memory; reply `I4 A "<sn>"`, or `@ A "<sn>"` from some models), then
//!   `I2` (type and capacity; a model without it keeps the serial number alone). Only then
//!   is `Connected { device }` reported, e.g. `MT-SICS scale SN 0123456789 (XS205 220 g)`.
//!   An unanswered or refused `@` means the link is unusable ([`ScaleCore::poll_close`]).
//! * **One command in flight**, each with its timeout from [`ScaleSettings`] (`S`
//!   `stable_timeout_s`, `SI` `immediate_timeout_s`, `T`/`Z` `tare_timeout_s`, `@`/`I2`
//!   `identify_timeout_s`, the `I4` marker `resync_timeout_s`). A timeout runs from the
//!   moment the core queues the command's bytes (the shell writes them at once). A reply
//!   received at or after the deadline is too late: the command has already ended in
//!   `Timeout`.
//! * **Every event names the command it answers** (`Tared`, `Reading`, `OutOfRange`,
//!   `Error`, `Timeout` carry its [`RequestId`]); `Connected` and `Disconnected` bracket a
//!   connection. A command given while the link is down or still identifying is answered
//!   at once with `Error` (`scale not connected`).
//! * **Tare tracking**: the `@` of every connection clears the scale's tare; a tare or zero
//!   sets it; an `I4 A "…"` line nobody asked for is a power-up banner — the scale
//!   restarted and the tare is gone. A read is refused (`Error`, without sending `S`)
//!   until the next tare, because the weight would include the glass; a read whose reply
//!   follows a banner is refused too.
//! * **Units**: `g`, `kg` and `mg` are converted to grams; any other unit (`lb`, `oz`, …)
//!   or none is refused as an `Error`, never guessed. `S D` (dynamic) is never taken as
//!   the answer to `S` (stable); `SI` accepts it, reported as not stable.
//! * **Garbage**: lines are framed by [`LineReader`] (CR LF, LF or CR; 128-byte cap);
//!   non-ASCII, overlong and unknown lines that do not answer the command in flight are
//!   discarded and counted ([`ScaleStats`]); an unreadable line that starts like the reply
//!   (`S S \xff…` to `S`) ends the command with `Error`.
//!
//! ## Resynchronisation
//!
//! MT-SICS replies carry no request id, so the only thing that ties a reply to its command
//! is order. The core keeps track of whether that order can be trusted. It is **out of
//! sync** after
//!
//! * a command (or `I2`) timed out — its late reply may still come;
//! * any line that does not fit the command in flight: a reply of another kind, `S D` to
//!   `S`, an unreadable line, a power-up banner, or any byte while nothing is in flight (a
//!   duplicate, an unsolicited line, a late reply);
//! * any line or partial line that arrived before the bytes of the command in flight left
//!   (`poll_transmit`): it cannot be that command's reply.
//!
//! A line that does not fit does not end the command in flight: it keeps waiting for its
//! own reply (a stray `S D` before the `S S` is common), and the core resynchronises
//! before the *next* command. Before that command leaves, an out-of-sync core sends the
//! marker `I4`, whose reply `I4 A "<sn>"` cannot be mistaken for a weight or a tare and
//! must carry the serial number learnt when identifying; every line before that reply is
//! discarded. A scale answers in order, so every line after the marker's reply answers a
//! command sent after it: **a reading is always the reply to its own command**. Then the
//! command is sent, and its own timeout starts: the command's timeout covers the command
//! alone, the marker has its own.
//!
//! * The marker unanswered within `resync_timeout_s`: the command that waited for it ends
//!   in `Timeout` (it was never sent; [`ScaleError::ResyncTimeout`] for the typed
//!   outcome); the core stays out of sync and the next command starts with a new marker.
//!   The core never retries on its own: one marker per command, and a command whose
//!   marker failed is the session's to retry. A silent scale therefore costs each command
//!   `resync_timeout_s` and nothing is sent but markers.
//! * The marker answered with another serial number: another scale is on the link. The
//!   waiting command ends in `Error`, the core reports `Disconnected` and asks its shell
//!   to close the link ([`ScaleCore::poll_close`]); the next connection identifies anew.
//! * Limits, stated honestly: an `I4 A` line is the marker's reply *and* the power-up
//!   banner. While a marker is in flight the first `I4 A "<sn>"` is taken as its reply; at
//!   any other time it counts as a banner (tare lost). So the late reply of a marker that
//!   timed out makes a later, in-sync core declare the tare lost — a false alarm on the
//!   safe side; so does a scale that duplicates its `I4` replies (every reading refused as
//!   "restarted", none shifted). A restart that swallows the marker itself is the one
//!   case the banner cannot reveal. And a duplicated reply that arrives only after the
//!   *next* command was sent cannot be told from that command's reply by any MT-SICS
//!   client.
//!
//! ## Worst-case time from a command to its event
//!
//! In the core, a command given while no other is pending gets its event within
//! `resync_timeout_s` (the marker, when out of sync) + the command's own timeout (a
//! command given while identifying is refused at once, so identification never adds to
//! it). The
//! threaded shell takes up to one `poll_read_timeout_s` to hand the command to the core
//! and up to one more to notice the deadline. [`ScaleSettings::worst_case_reply_s`] (reads)
//! and [`ScaleSettings::worst_case_tare_s`] return that total; the session's own reading
//! and tare deadlines must be longer. A command given while another is still pending
//! waits for it first (the session sends one at a time).
//!
//! ## The shells
//!
//! * [`ScaleClient`]: one worker thread owns the link and the core; it takes the commands
//!   sent, writes what the core transmits, reads the link (blocking up to
//!   `poll_read_timeout_s`), feeds bytes and the clock to the core, and reconnects every
//!   `reconnect_interval_s` after a lost link or a `poll_close`. A link lost under a
//!   pending command ends it with `Disconnected` (the session drops its request then); a
//!   link the core drops ends it with `Error` first. A panic inside the worker is caught:
//!   the pending command gets `Error`, a reported connection `Disconnected`, and the
//!   worker then refuses every command, saying it panicked — never a silent hang.
//! * [`ScaleDriver`]: the same core pumped on the caller's thread, one blocking call per
//!   command (`identify`, `tare`, `zero`, `read`, `idle`) with typed [`ScaleError`]s.
//!
//! ## What it does not do
//!
//! It makes no session decision: it never retries a command (a retried tare or reading is
//! the session's call), never judges a weight (a false zero is the session's to catch),
//! and reports what the scale said with the id of the command it answers. It does not
//! speak MT-SICS streaming (`SIR`) or multi-line (`B`) replies, and converts no units
//! other than g/kg/mg.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::ops::RangeInclusive;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use pourlab::session::fault::LinkCause;

use crate::devices::LinkPhase;
use pourlab::session::protocol::{ReadMode, RequestId, ScaleCommand, ScaleEvent};
use serde::{Deserialize, Serialize};

use crate::link::{self, Endpoint, Link};
use crate::mtsics::{self, LineError, LineReader, Reply, ReplyError, Request};

/// The range of every reply timeout and of the resync timeout (s).
pub const TIMEOUT_RANGE_S: RangeInclusive<f64> = 0.001..=3600.0;
/// The range of `reconnect_interval_s` (s).
pub const RECONNECT_RANGE_S: RangeInclusive<f64> = 0.01..=3600.0;
/// The range of `poll_read_timeout_s` (s).
pub const POLL_READ_RANGE_S: RangeInclusive<f64> = 0.001..=1.0;

/// Timeouts of the scale driver (s), the hardware config's `scale` section. Every field
/// has a range ([`ScaleSettings::validate`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ScaleSettings {
    /// Wait for the reply to `S` (a stable weight can take seconds). In
    /// [`TIMEOUT_RANGE_S`], 0.001–3600 s.
    pub stable_timeout_s: f64,
    /// Wait for the reply to `SI`. In [`TIMEOUT_RANGE_S`].
    pub immediate_timeout_s: f64,
    /// Wait for the reply to `T` and `Z`. In [`TIMEOUT_RANGE_S`].
    pub tare_timeout_s: f64,
    /// Wait for the replies to `@` and `I2` when identifying. In [`TIMEOUT_RANGE_S`].
    pub identify_timeout_s: f64,
    /// Wait for the reply to the resynchronisation marker `I4` (see the module docs). It
    /// should cover a command the scale may still be working on (a pending `S`), since the
    /// scale answers in order. In [`TIMEOUT_RANGE_S`].
    pub resync_timeout_s: f64,
    /// Pause between connection attempts. In [`RECONNECT_RANGE_S`], 0.01–3600 s.
    pub reconnect_interval_s: f64,
    /// The link's read timeout: how long one read waits for data, so also how late the
    /// threaded client may notice a command, a deadline or a stop. In
    /// [`POLL_READ_RANGE_S`], 0.001–1 s.
    pub poll_read_timeout_s: f64,
}

impl Default for ScaleSettings {
    fn default() -> Self {
        Self {
            stable_timeout_s: 10.0,
            immediate_timeout_s: 2.0,
            tare_timeout_s: 5.0,
            identify_timeout_s: 3.0,
            resync_timeout_s: 3.0,
            reconnect_interval_s: 1.0,
            poll_read_timeout_s: 0.02,
        }
    }
}

/// A scale setting out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scale setting `{field}` = {value}: must be a number of seconds in [{min}, {max}]")]
pub struct ScaleSettingsError {
    /// The setting's name as in the config, e.g. `stable_timeout_s`.
    pub field: &'static str,
    /// The value given (s), which may be NaN or infinite.
    pub value: f64,
    /// The smallest value allowed (s).
    pub min: f64,
    /// The largest value allowed (s).
    pub max: f64,
}

impl ScaleSettings {
    /// The same settings with every command timeout divided by `time_scale` (a simulator
    /// running `time_scale` times faster than real time answers that much sooner); the
    /// reconnect pause and the read polling stay on the wall clock.
    pub fn at_time_scale(&self, time_scale: f64) -> ScaleSettings {
        let t = time_scale;
        ScaleSettings {
            stable_timeout_s: self.stable_timeout_s / t,
            immediate_timeout_s: self.immediate_timeout_s / t,
            tare_timeout_s: self.tare_timeout_s / t,
            identify_timeout_s: self.identify_timeout_s / t,
            resync_timeout_s: self.resync_timeout_s / t,
            ..*self
        }
    }

    /// Checks every field against its range (which also excludes NaN and infinities); the
    /// error names the field and the range.
    pub fn validate(&self) -> Result<(), ScaleSettingsError> {
        for (field, value, range) in [
            ("stable_timeout_s", self.stable_timeout_s, TIMEOUT_RANGE_S),
            ("immediate_timeout_s", self.immediate_timeout_s, TIMEOUT_RANGE_S),
            ("tare_timeout_s", self.tare_timeout_s, TIMEOUT_RANGE_S),
            ("identify_timeout_s", self.identify_timeout_s, TIMEOUT_RANGE_S),
            ("resync_timeout_s", self.resync_timeout_s, TIMEOUT_RANGE_S),
            ("reconnect_interval_s", self.reconnect_interval_s, RECONNECT_RANGE_S),
            ("poll_read_timeout_s", self.poll_read_timeout_s, POLL_READ_RANGE_S),
        ] {
            if !range.contains(&value) {
                return Err(ScaleSettingsError { field, value, min: *range.start(), max: *range.end() });
            }
        }
        Ok(())
    }

    /// The longest time from the session's `Read { mode }` to its event, through the
    /// threaded [`ScaleClient`]: `poll_read_timeout_s` (until the worker takes the
    /// command) + `resync_timeout_s` (the marker, when out of sync) + the read's own
    /// timeout + `poll_read_timeout_s` (until the worker notices its deadline). With the
    /// defaults: 13.04 s stable, 5.04 s immediate. The session's reading deadline must be
    /// longer. It holds for a command given while no other is pending.
    pub fn worst_case_reply_s(&self, mode: ReadMode) -> f64 {
        let own = match mode {
            ReadMode::Stable => self.stable_timeout_s,
            ReadMode::Immediate => self.immediate_timeout_s,
        };
        self.resync_timeout_s + own + 2.0 * self.poll_read_timeout_s
    }

    /// The longest time from the session's `Tare` to its event, as
    /// [`Self::worst_case_reply_s`]: 8.04 s with the defaults.
    pub fn worst_case_tare_s(&self) -> f64 {
        self.resync_timeout_s + self.tare_timeout_s + 2.0 * self.poll_read_timeout_s
    }

    fn timeout_s(&self, request: Request) -> f64 {
        match request {
            Request::Reset | Request::Identify => self.identify_timeout_s,
            Request::SerialNumber => self.resync_timeout_s,
            Request::Stable => self.stable_timeout_s,
            Request::Immediate => self.immediate_timeout_s,
            Request::Zero | Request::Tare => self.tare_timeout_s,
        }
    }
}

/// A weight read from the scale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weight {
    /// Net weight (g), converted from the reply's g, kg or mg; may be negative.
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
    /// No reply in time. A late reply is discarded by the resynchronisation.
    #[error("no reply to `{command}` within {after_s} s")]
    Timeout {
        /// The command's MT-SICS name (`@`, `I2`, `S`, `SI`, `T` or `Z`).
        command: String,
        /// The timeout that ran out (s), the [`ScaleSettings`] one for that command.
        after_s: f64,
    },
    /// The resynchronisation marker before the command was not answered in time: the
    /// command was not sent.
    #[error("the scale did not answer the resynchronisation marker `I4` within {after_s} s; `{command}` was not sent")]
    ResyncTimeout {
        /// The command that waited for the marker.
        command: String,
        /// The marker's timeout (s).
        after_s: f64,
    },
    /// `<cmd> I`: the scale could not do it now (no stable weight in time, or busy).
    #[error("`{command} I`: no stable weight in time, or the scale is busy")]
    Busy {
        /// The reply's command token.
        command: String,
    },
    /// `<cmd> +`: the load is over the scale's range; the session gets `OutOfRange`.
    #[error("`{command} +`: overload — the load is over the scale's range")]
    Overload {
        /// The reply's command token.
        command: String,
    },
    /// `<cmd> -`: below the scale's range (pan missing?); the session gets `OutOfRange`.
    #[error("`{command} -`: underload — below the scale's range (is the pan in place?)")]
    Underload {
        /// The reply's command token.
        command: String,
    },
    /// `ES`, `ET`, `EL` or a hardware error (`S S Error 10b`).
    #[error("the scale answered `{reply}` to `{command}`: {meaning}")]
    Device {
        /// The MT-SICS name of the command that got the reply (`S`, `T`, …).
        command: String,
        /// The scale's reply line as received (`ES`, `S S Error 10b`, …).
        reply: String,
        /// What that reply means, in words for the operator.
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
        /// Why it cannot be read, in the line reader's or the reply parser's words.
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
    /// No connection to the scale.
    #[error("scale not connected")]
    NotConnected,
    /// Connected, but the scale is still being identified.
    #[error("scale not connected yet (identifying it)")]
    Identifying,
    /// The resynchronisation marker was answered with another serial number.
    #[error(
        "the scale answered `I4` with serial number `{got}`, but it identified as `{expected}`: another scale is on the link; reconnecting"
    )]
    WrongScale {
        /// The serial number learnt when identifying.
        expected: String,
        /// The one in the marker's reply.
        got: String,
    },
    /// The link reached its end (the scale or the network closed it).
    #[error("the scale closed the connection")]
    Disconnected,
    /// Reading or writing the link failed (the I/O error's text); the client reconnects.
    #[error("scale link error: {0}")]
    Io(String),
    /// The driver was told to stop while waiting.
    #[error("the scale command was cancelled (the driver is stopping)")]
    Cancelled,
    /// The scale runs at another time scale than the session (a simulator's `I2` says
    /// `time-scale=x`; a real scale runs in real time).
    #[error(
        "the scale runs at {declared}× real time (its I2: `{model}`), this session at {expected}×: run the session with --speed {declared} (a real scale runs in real time: --speed 1)"
    )]
    TimeScale {
        /// What the scale declares.
        declared: f64,
        /// The time scale the session runs at ([`ScaleCore::expect_time_scale`]).
        expected: f64,
        /// The text of the scale's `I2` reply (a simulator's says `time-scale=<x>`).
        model: String,
    },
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
    /// Connections made (`connected` calls).
    pub connections: usize,
    /// Lines read that answered no command in flight (unsolicited, late, duplicated,
    /// unreadable, discarded by a resynchronisation; a partial line left before a command
    /// counts as one).
    pub discarded: usize,
    /// Of those, lines that could not be read at all (non-ASCII, overlong).
    pub unreadable: usize,
    /// The last discarded line (escaped).
    pub last_discarded: Option<String>,
    /// Commands that ended in `Timeout` (their own, or their marker's).
    pub timeouts: usize,
    /// `I4` markers sent because the core was out of sync (see the module docs).
    pub resyncs: usize,
    /// Markers that were not answered in time.
    pub marker_timeouts: usize,
    /// Power-up banners seen (scale restarts).
    pub restarts: usize,
}

/// What a command asks of the scale: the session's two commands and a zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScaleOp {
    /// `T`: the session's tare; the reply `T S <w>` gives the tare weight.
    Tare,
    /// `Z` (a reference like a tare; the session has no zero command).
    Zero,
    /// `S` (stable) or `SI` (immediate).
    Read(ReadMode),
}

impl ScaleOp {
    fn request(self) -> Request {
        match self {
            Self::Tare => Request::Tare,
            Self::Zero => Request::Zero,
            Self::Read(ReadMode::Stable) => Request::Stable,
            Self::Read(ReadMode::Immediate) => Request::Immediate,
        }
    }
}

/// What a command gave when it succeeded (the `Ok` of [`ScaleOutcome::Done`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScaleAnswer {
    /// `T S <w>`: the tare weight (g).
    Tared {
        /// The tare weight (g) the scale reported, which it now subtracts.
        grams: f64,
    },
    /// `Z A`: zero set; the session sees it as `Tared` with 0 g.
    Zeroed,
    /// The net weight and its stability, from `S` or `SI`.
    Weight(Weight),
}

/// What the core reports, with typed errors ([`ScaleCore::poll_outcome`]); the session's
/// [`ScaleEvent`]s are these mapped by [`ScaleOutcome::to_event`].
#[derive(Debug, Clone, PartialEq)]
pub enum ScaleOutcome {
    /// Identified: `MT-SICS scale SN … (…)`.
    Connected {
        /// What the scale is, e.g. `MT-SICS scale SN 0123456789 (XS205 220 g)`.
        device: String,
    },
    /// Identifying failed; the core asks to close the link (no event: `Connected` was
    /// never reported on it).
    NotIdentified(ScaleError),
    /// A command (the session's, or a zero) ended, with its answer or its error.
    Done {
        /// The id the command was submitted with ([`ScaleCore::submit`]).
        id: RequestId,
        /// What it asked of the scale: tare, zero or a read.
        op: ScaleOp,
        /// The answer, or why it failed (refused, timed out, out of range, …).
        result: Result<ScaleAnswer, ScaleError>,
    },
    /// The connection that reported `Connected` is gone (why); it ends every pending
    /// command.
    Disconnected(LinkCause),
}

impl ScaleOutcome {
    /// The session's event: `Timeout` for both timeouts, `OutOfRange` for `+`/`-`, `Error`
    /// with the error's text for every other failure; a zero's success is `Tared` with
    /// 0 g. `NotIdentified` has none.
    pub fn to_event(&self) -> Option<ScaleEvent> {
        Some(match self {
            Self::Connected { device } => ScaleEvent::Connected { device: device.clone() },
            Self::NotIdentified(_) => return None,
            Self::Disconnected(cause) => ScaleEvent::Disconnected { cause: cause.clone() },
            Self::Done { id, op, result } => {
                let id = *id;
                match result {
                    Ok(ScaleAnswer::Tared { grams }) => ScaleEvent::Tared { id, tare_g: *grams },
                    Ok(ScaleAnswer::Zeroed) => ScaleEvent::Tared { id, tare_g: 0.0 },
                    Ok(ScaleAnswer::Weight(w)) => {
                        let mode = match op {
                            ScaleOp::Read(mode) => *mode,
                            ScaleOp::Tare | ScaleOp::Zero => ReadMode::Stable,
                        };
                        ScaleEvent::Reading { id, grams: w.grams, stable: w.stable, mode }
                    }
                    Err(ScaleError::Timeout { .. } | ScaleError::ResyncTimeout { .. }) => ScaleEvent::Timeout { id },
                    Err(ScaleError::Overload { .. }) => ScaleEvent::OutOfRange { id, overload: true },
                    Err(ScaleError::Underload { .. }) => ScaleEvent::OutOfRange { id, overload: false },
                    Err(e) => ScaleEvent::Error { id, message: e.to_string() },
                }
            }
        })
    }
}

/// Where the core's link is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ScaleLink {
    /// No link open; commands are refused at once (`scale not connected`).
    Down,
    /// Connected; `@` and `I2` under way.
    Identifying,
    /// `Connected` reported (or assumed): commands go out.
    Up,
}

/// A command of the session (or a zero) with its id.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Pending {
    id: RequestId,
    op: ScaleOp,
}

/// What the request in flight is for.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Awaiting {
    /// `@` of the identification.
    Reset,
    /// `I2` of the identification.
    Type,
    /// The `I4` marker before the first queued command.
    Marker,
    /// A session command (or a zero), sent after the marker if one was needed.
    Command(Pending),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct InFlight {
    what: Awaiting,
    request: Request,
    deadline_s: f64,
    timeout_s: f64,
}

/// The sans-IO scale driver (see the module docs): feed it the connection's lifecycle,
/// the scale's bytes, the session's commands and the clock; take bytes to write, events,
/// and when to call it again. Time is seconds on any monotonic clock.
#[derive(Debug)]
pub struct ScaleCore {
    settings: ScaleSettings,
    /// The session's pace: a scale declaring another is refused.
    expected_time_scale: Option<f64>,
    /// Set once a scale was refused for good (another time scale): no identification
    /// again, every command fails with it.
    refused: Option<ScaleError>,
    link: ScaleLink,
    reader: LineReader,
    transmit: VecDeque<Vec<u8>>,
    outcomes: VecDeque<ScaleOutcome>,
    close: Option<String>,
    serial: Option<String>,
    device: Option<String>,
    problem: Option<String>,
    tare: TareState,
    announced: bool,
    in_sync: bool,
    in_flight: Option<InFlight>,
    queue: VecDeque<Pending>,
    stats: ScaleStats,
}

impl ScaleCore {
    /// A core with `settings`, which must be valid; the link is down.
    pub fn new(settings: ScaleSettings) -> Result<Self, ScaleSettingsError> {
        settings.validate()?;
        Ok(Self {
            settings,
            expected_time_scale: None,
            refused: None,
            link: ScaleLink::Down,
            reader: LineReader::new(),
            transmit: VecDeque::new(),
            outcomes: VecDeque::new(),
            close: None,
            serial: None,
            device: None,
            problem: None,
            tare: TareState::NotTared,
            announced: false,
            in_sync: false,
            in_flight: None,
            queue: VecDeque::new(),
            stats: ScaleStats::default(),
        })
    }

    /// The timeouts the core was made with (validated by [`ScaleCore::new`]).
    pub fn settings(&self) -> &ScaleSettings {
        &self.settings
    }

    /// Where the link is.
    pub fn link_state(&self) -> ScaleLink {
        self.link
    }

    /// True between `Connected` and the end of that connection.
    pub fn announced(&self) -> bool {
        self.announced
    }

    /// False when the next command will be preceded by the `I4` marker.
    pub fn in_sync(&self) -> bool {
        self.in_sync
    }

    /// The serial number learnt when identifying (or from the first marker's reply).
    pub fn serial(&self) -> Option<&str> {
        self.serial.as_deref()
    }

    /// The description reported with `Connected`.
    pub fn device(&self) -> Option<&str> {
        self.device.as_deref()
    }

    /// Why the link last went down or was dropped, if it did.
    pub fn last_problem(&self) -> Option<&str> {
        self.problem.as_deref()
    }

    /// What the core knows about the tare.
    pub fn tare_state(&self) -> TareState {
        self.tare
    }

    /// Discarded lines, timeouts, markers and restarts counted since the core was made.
    pub fn stats(&self) -> &ScaleStats {
        &self.stats
    }

    /// The ids of the commands not yet answered: the one in flight (or waiting for its
    /// marker) first.
    pub fn pending_ids(&self) -> Vec<RequestId> {
        let flying = match self.in_flight {
            Some(InFlight { what: Awaiting::Command(p), .. }) => Some(p.id),
            _ => None,
        };
        flying.into_iter().chain(self.queue.iter().map(|p| p.id)).collect()
    }

    // ---------------------------------------------------------------- connection lifecycle

    /// Refuse a scale whose `I2` declares another time scale than `time_scale` (session
    /// seconds per wall second; a scale that declares none runs in real time). The refusal
    /// is reported once, as `Connected` then `Disconnected` with the cause naming both
    /// numbers; the core then identifies no scale again and fails every command with it.
    pub fn expect_time_scale(&mut self, time_scale: f64) {
        self.expected_time_scale = Some(time_scale);
    }

    /// Why the core refuses every scale for good (another time scale), if it does.
    pub fn refused(&self) -> Option<&ScaleError> {
        self.refused.as_ref()
    }

    /// A connection to the scale is open at `now_s`: the identification starts (`@`).
    pub fn connected(&mut self, now_s: f64) {
        if let Some(e) = &self.refused {
            self.close = Some(e.to_string());
            return;
        }
        if self.link != ScaleLink::Down {
            self.connection_lost(LinkCause::Replaced);
        }
        self.reset_link();
        self.stats.connections += 1;
        self.link = ScaleLink::Identifying;
        self.tare = TareState::NotTared;
        self.serial = None;
        self.device = None;
        self.send(Awaiting::Reset, Request::Reset, now_s);
    }

    /// A connection is open and the caller vouches that nothing is pending on it: the core
    /// is up at once, without identifying (no `Connected`), in sync, not tared. The serial
    /// number is then learnt from the first marker's reply. For [`ScaleDriver`], whose
    /// user calls `identify` when wanted.
    pub fn assume_connected(&mut self, _now_s: f64) {
        if self.link != ScaleLink::Down {
            self.connection_lost(LinkCause::Replaced);
        }
        self.reset_link();
        self.stats.connections += 1;
        self.link = ScaleLink::Up;
        self.tare = TareState::NotTared;
        self.serial = None;
        self.device = None;
        self.in_sync = true;
    }

    /// The connection closed or failed (`cause`), as the shell saw it. Reports
    /// `Disconnected` if `Connected` was reported on it; pending commands end with it.
    pub fn connection_lost(&mut self, cause: LinkCause) {
        if self.link != ScaleLink::Down {
            self.problem = Some(format!("connection lost: {cause}"));
        }
        if self.announced {
            self.outcomes.push_back(ScaleOutcome::Disconnected(cause));
        }
        self.go_down();
    }

    /// Once, after the core decided the link is unusable (identification failed, another
    /// scale answered the marker): why. The shell closes the link and reconnects.
    pub fn poll_close(&mut self) -> Option<String> {
        self.close.take()
    }

    fn reset_link(&mut self) {
        self.reader.clear();
        self.transmit.clear();
        self.in_flight = None;
        self.queue.clear();
        self.close = None;
        self.in_sync = false;
    }

    fn go_down(&mut self) {
        self.reset_link();
        self.link = ScaleLink::Down;
        self.announced = false;
    }

    /// The core drops the link: every pending command ends with `error`, then
    /// `Disconnected` (if it was reported connected), then `poll_close`.
    fn fail_link(&mut self, error: ScaleError) {
        let mut pending: Vec<Pending> = Vec::new();
        if let Some(InFlight { what: Awaiting::Command(p), .. }) = self.in_flight {
            pending.push(p);
        }
        pending.extend(self.queue.drain(..));
        for p in pending {
            self.outcomes.push_back(ScaleOutcome::Done { id: p.id, op: p.op, result: Err(error.clone()) });
        }
        if self.announced {
            let cause = match &error {
                ScaleError::Disconnected => LinkCause::Closed,
                ScaleError::Io(e) => LinkCause::Io { error: e.clone() },
                other => LinkCause::Refused { problem: other.to_string() },
            };
            self.outcomes.push_back(ScaleOutcome::Disconnected(cause));
        }
        self.go_down();
        self.problem = Some(error.to_string());
        self.close = Some(error.to_string());
    }

    fn fail_identify(&mut self, error: ScaleError) {
        self.outcomes.push_back(ScaleOutcome::NotIdentified(error.clone()));
        self.go_down();
        let why = format!("identifying the scale failed: {error}");
        self.problem = Some(why.clone());
        self.close = Some(why);
    }

    // ---------------------------------------------------------------- outgoing

    /// The next bytes to write: one MT-SICS command with CR LF.
    ///
    /// Handing out a command's bytes is when they leave: a partial line still buffered then
    /// arrived before the command and cannot begin its reply; it is discarded (and the core
    /// resynchronises before the next command).
    pub fn poll_transmit(&mut self) -> Option<Vec<u8>> {
        let bytes = self.transmit.pop_front()?;
        if self.reader.has_partial() {
            self.reader.clear();
            self.discard_text("(a partial line left when a command was sent)".into());
            self.in_sync = false;
        }
        Some(bytes)
    }

    /// The next event for the session.
    pub fn poll_event(&mut self) -> Option<ScaleEvent> {
        while let Some(outcome) = self.outcomes.pop_front() {
            if let Some(event) = outcome.to_event() {
                return Some(event);
            }
        }
        None
    }

    /// The next outcome with its typed error (the same queue as [`Self::poll_event`]:
    /// use one of the two).
    pub fn poll_outcome(&mut self) -> Option<ScaleOutcome> {
        self.outcomes.pop_front()
    }

    /// When [`Self::handle_timeout`] is due: the deadline of the request in flight.
    pub fn poll_timeout(&self) -> Option<f64> {
        self.in_flight.map(|f| f.deadline_s)
    }

    fn send(&mut self, what: Awaiting, request: Request, now_s: f64) {
        let timeout_s = self.settings.timeout_s(request);
        self.transmit.push_back(request.encode().to_vec());
        self.in_flight = Some(InFlight { what, request, deadline_s: now_s + timeout_s, timeout_s });
    }

    /// Carries out one of the session's commands at `now_s`.
    pub fn command(&mut self, cmd: &ScaleCommand, now_s: f64) {
        match cmd {
            ScaleCommand::Tare { id } => self.submit(*id, ScaleOp::Tare, now_s),
            ScaleCommand::Read { id, mode } => self.submit(*id, ScaleOp::Read(*mode), now_s),
        }
    }

    /// Carries out `op` for the request `id` at `now_s`: sent at once when nothing is in
    /// flight and the core is in sync, after the marker's reply when it is out of sync,
    /// after the pending commands otherwise. Refused at once when not connected, and a
    /// read when the tare is not valid.
    pub fn submit(&mut self, id: RequestId, op: ScaleOp, now_s: f64) {
        self.handle_timeout(now_s);
        if let Some(e) = &self.refused {
            self.outcomes.push_back(ScaleOutcome::Done { id, op, result: Err(e.clone()) });
            return;
        }
        let refused = match self.link {
            ScaleLink::Down => ScaleError::NotConnected,
            ScaleLink::Identifying => ScaleError::Identifying,
            ScaleLink::Up => {
                self.queue.push_back(Pending { id, op });
                self.dispatch(now_s);
                return;
            }
        };
        self.outcomes.push_back(ScaleOutcome::Done { id, op, result: Err(refused) });
    }

    /// Sends the next queued command (or the marker before it) if nothing is in flight.
    fn dispatch(&mut self, now_s: f64) {
        while self.link == ScaleLink::Up && self.in_flight.is_none() {
            let Some(&next) = self.queue.front() else { return };
            if let ScaleOp::Read(_) = next.op {
                let refused = match self.tare {
                    TareState::Tared => None,
                    TareState::NotTared => Some(ScaleError::NotTared),
                    TareState::Lost => Some(ScaleError::TareLost),
                };
                if let Some(e) = refused {
                    self.queue.pop_front();
                    self.outcomes.push_back(ScaleOutcome::Done { id: next.id, op: next.op, result: Err(e) });
                    continue;
                }
            }
            if self.in_sync {
                self.queue.pop_front();
                self.send(Awaiting::Command(next), next.op.request(), now_s);
            } else {
                self.stats.resyncs += 1;
                self.send(Awaiting::Marker, Request::SerialNumber, now_s);
            }
        }
    }

    // ---------------------------------------------------------------- incoming

    /// Bytes received from the scale at `now_s`. Deadlines up to `now_s` are handled
    /// first: a reply received at its deadline is too late.
    pub fn handle_input(&mut self, bytes: &[u8], now_s: f64) {
        if self.link == ScaleLink::Down {
            return;
        }
        self.handle_timeout(now_s);
        if self.link == ScaleLink::Down {
            return;
        }
        for line in self.reader.push(bytes) {
            self.line(line, now_s);
            if self.link == ScaleLink::Down {
                return;
            }
        }
        if self.in_flight.is_none() && self.reader.has_partial() {
            self.in_sync = false;
        }
    }

    fn line(&mut self, line: Result<String, LineError>, now_s: f64) {
        // a line that arrived before the request's bytes left cannot be its reply
        let Some(flight) = self.in_flight.filter(|_| self.transmit.is_empty()) else {
            return self.stray(line);
        };
        let request = flight.request;
        let text = match line {
            Ok(text) => text,
            Err(e) => {
                let starts_like_reply = request.accepts(first_token(e.text()));
                return match flight.what {
                    Awaiting::Command(p) if starts_like_reply => {
                        self.stats.unreadable += 1;
                        let error = ScaleError::Malformed { line: e.text().to_string(), reason: e.to_string() };
                        self.finish(p, Err(error), now_s)
                    }
                    Awaiting::Reset if starts_like_reply => {
                        self.fail_identify(ScaleError::Malformed { line: e.text().to_string(), reason: e.to_string() })
                    }
                    Awaiting::Type if starts_like_reply => self.identified(None, now_s),
                    _ => self.stray(Err(e)),
                };
            }
        };
        if !request.accepts(first_token(&text)) {
            return self.stray(Ok(text));
        }
        let parsed = mtsics::parse_reply(&text);
        match flight.what {
            Awaiting::Reset => match parsed {
                Ok(Reply::Identity { serial }) => {
                    self.serial = Some(serial);
                    self.in_sync = true;
                    self.send(Awaiting::Type, Request::Identify, now_s);
                }
                Ok(reply) => self.fail_identify(unexpected(Request::Reset, &text, reply)),
                Err(e) => self.fail_identify(malformed(text, &e)),
            },
            Awaiting::Type => match parsed {
                Ok(Reply::Type { text }) => self.identified(Some(text.trim().to_string()), now_s),
                // a refusal (`ES`: a model without `I2`) or an odd reply: the serial is enough
                _ => self.identified(None, now_s),
            },
            Awaiting::Marker => match parsed {
                Ok(Reply::Identity { serial }) => match &self.serial {
                    Some(known) if *known != serial => {
                        self.fail_link(ScaleError::WrongScale { expected: known.clone(), got: serial })
                    }
                    _ => {
                        self.serial = Some(serial);
                        self.in_sync = true;
                        self.in_flight = None;
                        self.dispatch(now_s);
                    }
                },
                // `ES` and the like: not the marker's reply (it may answer an earlier command)
                _ => self.stray(Ok(text)),
            },
            Awaiting::Command(p) => match parsed {
                // `S` never answers `S D`: a stray streamed or immediate value
                Ok(Reply::Weight { stable: false, .. }) if request == Request::Stable => self.stray(Ok(text)),
                Ok(reply) => {
                    let result = self.answer(p.op, request, &text, reply);
                    self.finish(p, result, now_s)
                }
                Err(e @ ReplyError::Unit { .. }) => self.finish(p, Err(ScaleError::Unit(e)), now_s),
                Err(e) => self.finish(p, Err(malformed(text, &e)), now_s),
            },
        }
    }

    /// The identification is done: report `Connected`.
    fn identified(&mut self, model: Option<String>, now_s: f64) {
        let serial = self.serial.clone().unwrap_or_default();
        let device = match &model {
            Some(m) if !m.is_empty() => format!("MT-SICS scale SN {serial} ({m})"),
            _ => format!("MT-SICS scale SN {serial}"),
        };
        self.in_flight = None;
        self.link = ScaleLink::Up;
        self.announced = true;
        self.device = Some(device.clone());
        self.outcomes.push_back(ScaleOutcome::Connected { device });
        if let Some(expected) = self.expected_time_scale {
            let model = model.unwrap_or_default();
            let declared = crate::declared_time_scale(&model);
            if (declared - expected).abs() > 1e-9 * expected.abs().max(1.0) {
                let e = ScaleError::TimeScale { declared, expected, model };
                self.refused = Some(e.clone());
                return self.fail_link(e);
            }
        }
        self.dispatch(now_s);
    }

    /// The success or the failure a reply means for `op`; updates the tare.
    fn answer(&mut self, op: ScaleOp, request: Request, line: &str, reply: Reply) -> Result<ScaleAnswer, ScaleError> {
        match (op, reply) {
            (ScaleOp::Tare, Reply::Tared { grams }) => {
                self.tare = TareState::Tared;
                Ok(ScaleAnswer::Tared { grams })
            }
            (ScaleOp::Zero, Reply::Zeroed) => {
                self.tare = TareState::Tared;
                Ok(ScaleAnswer::Zeroed)
            }
            // checked after the reply: a restart banner just before it counts
            (ScaleOp::Read(_), Reply::Weight { stable, grams }) => match self.tare {
                TareState::Tared => Ok(ScaleAnswer::Weight(Weight { grams, stable })),
                TareState::NotTared => Err(ScaleError::NotTared),
                TareState::Lost => Err(ScaleError::TareLost),
            },
            (_, reply) => Err(unexpected(request, line, reply)),
        }
    }

    fn finish(&mut self, p: Pending, result: Result<ScaleAnswer, ScaleError>, now_s: f64) {
        self.in_flight = None;
        self.outcomes.push_back(ScaleOutcome::Done { id: p.id, op: p.op, result });
        self.dispatch(now_s);
    }

    /// A line that answers nothing in flight: discarded, counted, checked for a restart
    /// banner; the core is out of sync.
    fn stray(&mut self, line: Result<String, LineError>) {
        let text = match line {
            Ok(line) => {
                if self.link == ScaleLink::Up && matches!(mtsics::parse_reply(&line), Ok(Reply::Identity { .. })) {
                    self.tare = TareState::Lost;
                    self.stats.restarts += 1;
                }
                line
            }
            Err(e) => {
                self.stats.unreadable += 1;
                e.text().to_string()
            }
        };
        self.discard_text(text);
        self.in_sync = false;
    }

    fn discard_text(&mut self, text: String) {
        self.stats.discarded += 1;
        self.stats.last_discarded = Some(text);
    }

    // ---------------------------------------------------------------- time

    /// Lets time pass to `now_s`: the request in flight times out at its deadline.
    pub fn handle_timeout(&mut self, now_s: f64) {
        let Some(flight) = self.in_flight else { return };
        if now_s < flight.deadline_s {
            return;
        }
        self.in_flight = None;
        // bytes never handed out never reached the scale; what did may still be answered
        self.transmit.clear();
        self.in_sync = false;
        let after_s = flight.timeout_s;
        match flight.what {
            Awaiting::Reset => {
                self.fail_identify(ScaleError::Timeout { command: Request::Reset.name().into(), after_s })
            }
            Awaiting::Type => self.identified(None, now_s),
            Awaiting::Marker => {
                self.stats.marker_timeouts += 1;
                if let Some(p) = self.queue.pop_front() {
                    self.stats.timeouts += 1;
                    let error = ScaleError::ResyncTimeout { command: p.op.request().name().into(), after_s };
                    self.outcomes.push_back(ScaleOutcome::Done { id: p.id, op: p.op, result: Err(error) });
                }
                self.dispatch(now_s);
            }
            Awaiting::Command(p) => {
                self.stats.timeouts += 1;
                if matches!(p.op, ScaleOp::Tare | ScaleOp::Zero) {
                    // a late `T S` may still come: what the scale's tare is now is unknown
                    self.tare = TareState::NotTared;
                }
                let error = ScaleError::Timeout { command: flight.request.name().into(), after_s };
                self.finish(p, Err(error), now_s);
            }
        }
    }
}

fn first_token(line: &str) -> &str {
    line.split_whitespace().next().unwrap_or("")
}

fn malformed(line: String, e: &ReplyError) -> ScaleError {
    let reason = match e {
        ReplyError::Malformed { reason, .. } => reason.clone(),
        other => other.to_string(),
    };
    ScaleError::Malformed { line, reason }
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

fn is_retry(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}

/// Writes `bytes` and flushes, retrying a link that is momentarily full until `give_up`
/// says so.
fn write_patiently(link: &mut impl Write, bytes: &[u8], mut give_up: impl FnMut() -> bool) -> io::Result<()> {
    let stalled = || io::Error::new(io::ErrorKind::TimedOut, "writing to the scale stalled past the deadline");
    let mut rest = bytes;
    while !rest.is_empty() {
        match link.write(rest) {
            Ok(0) => return Err(io::Error::new(io::ErrorKind::WriteZero, "the scale link accepts no more bytes")),
            Ok(n) => rest = &rest[n.min(rest.len())..],
            Err(e) if is_retry(&e) && !give_up() => {}
            Err(e) if is_retry(&e) => return Err(stalled()),
            Err(e) => return Err(e),
        }
    }
    loop {
        match link.flush() {
            Ok(()) => return Ok(()),
            Err(e) if is_retry(&e) && !give_up() => {}
            Err(e) if is_retry(&e) => return Err(stalled()),
            Err(e) => return Err(e),
        }
    }
}

// ------------------------------------------------------------------------------------
// The blocking wrapper
// ------------------------------------------------------------------------------------

/// A blocking driver: a [`ScaleCore`] pumped over a `Read + Write` link whose reads give
/// up after a short timeout (`TimedOut`/`WouldBlock` mean "no data yet"), one call per
/// command, on the wall clock. The link counts as connected from [`ScaleDriver::new`]
/// (nothing pending on it); [`ScaleDriver::identify`] identifies when wanted.
pub struct ScaleDriver<L: Read + Write> {
    link: L,
    settings: ScaleSettings,
    core: Result<ScaleCore, ScaleSettingsError>,
    epoch: Instant,
    cancel: Option<Arc<AtomicBool>>,
    next_id: u64,
    stats: ScaleStats,
}

impl<L: Read + Write> ScaleDriver<L> {
    /// A driver on `link`. The link's reads must return within about
    /// `settings.poll_read_timeout_s` when no data comes. With invalid settings every
    /// command fails with [`ScaleError::Settings`] and nothing is sent.
    pub fn new(link: L, settings: ScaleSettings) -> Self {
        let core = ScaleCore::new(settings).map(|mut core| {
            core.assume_connected(0.0);
            core
        });
        Self { link, settings, core, epoch: Instant::now(), cancel: None, next_id: 0, stats: ScaleStats::default() }
    }

    /// Makes every wait end with [`ScaleError::Cancelled`] once `flag` is set.
    pub fn with_cancel(mut self, flag: Arc<AtomicBool>) -> Self {
        self.cancel = Some(flag);
        self
    }

    /// The settings given to [`ScaleDriver::new`], even if they were invalid.
    pub fn settings(&self) -> &ScaleSettings {
        &self.settings
    }

    /// The link (tests inject bytes through it).
    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// Ends the driver and hands back its link.
    pub fn into_inner(self) -> L {
        self.link
    }

    /// The core's counters; all zero when the settings were invalid.
    pub fn stats(&self) -> &ScaleStats {
        match &self.core {
            Ok(core) => core.stats(),
            Err(_) => &self.stats,
        }
    }

    /// Lines discarded so far.
    pub fn discarded(&self) -> usize {
        self.stats().discarded
    }

    /// What the driver knows about the tare.
    pub fn tare_state(&self) -> TareState {
        self.core.as_ref().map_or(TareState::NotTared, ScaleCore::tare_state)
    }

    /// Resets the scale (`@`, which also clears its tare) and asks its type (`I2`).
    /// Returns a description such as `MT-SICS scale SN 0123456789 (XS205 220 g)`; when
    /// `I2` fails (some models lack it) the description keeps the serial number alone.
    /// After a failure the driver refuses commands until an identification succeeds.
    pub fn identify(&mut self) -> Result<String, ScaleError> {
        let now = self.now();
        self.core_mut()?.connected(now);
        self.pump(|o| match o {
            ScaleOutcome::Connected { device } => Some(Ok(device)),
            ScaleOutcome::NotIdentified(e) => Some(Err(e)),
            _ => None,
        })
    }

    /// Tares (`T`); returns the tare weight (g).
    pub fn tare(&mut self) -> Result<f64, ScaleError> {
        match self.run(ScaleOp::Tare)? {
            ScaleAnswer::Tared { grams } => Ok(grams),
            other => Err(ScaleError::Malformed { line: String::new(), reason: format!("not a tare: {other:?}") }),
        }
    }

    /// Sets zero (`Z`). A zero is a reference like a tare.
    pub fn zero(&mut self) -> Result<(), ScaleError> {
        self.run(ScaleOp::Zero).map(|_| ())
    }

    /// Reads the net weight: `S` (stable) or `SI` (immediate, `S D` means not stable).
    /// Refused with [`ScaleError::NotTared`] or [`ScaleError::TareLost`] when the scale
    /// has no valid tare.
    pub fn read(&mut self, mode: ReadMode) -> Result<Weight, ScaleError> {
        match self.run(ScaleOp::Read(mode))? {
            ScaleAnswer::Weight(w) => Ok(w),
            other => Err(ScaleError::Malformed { line: String::new(), reason: format!("not a weight: {other:?}") }),
        }
    }

    /// Reads what the link holds without sending anything (discarding it, noticing a
    /// restart banner or the end of the link). Blocks for at most one link read timeout.
    pub fn idle(&mut self) -> Result<(), ScaleError> {
        self.check_cancel()?;
        self.core_mut()?;
        self.read_once()
    }

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn core_mut(&mut self) -> Result<&mut ScaleCore, ScaleError> {
        self.core.as_mut().map_err(|e| ScaleError::Settings(e.clone()))
    }

    fn check_cancel(&self) -> Result<(), ScaleError> {
        match &self.cancel {
            Some(flag) if flag.load(Ordering::Relaxed) => Err(ScaleError::Cancelled),
            _ => Ok(()),
        }
    }

    fn run(&mut self, op: ScaleOp) -> Result<ScaleAnswer, ScaleError> {
        let id = RequestId(self.next_id);
        self.next_id = self.next_id.wrapping_add(1);
        let now = self.now();
        self.core_mut()?.submit(id, op, now);
        self.pump(|o| match o {
            ScaleOutcome::Done { id: got, result, .. } if got == id => Some(result),
            ScaleOutcome::Disconnected(_) => Some(Err(ScaleError::Disconnected)),
            _ => None,
        })
    }

    /// Writes, reads and lets time pass until `want` takes an outcome.
    fn pump<T>(
        &mut self,
        mut want: impl FnMut(ScaleOutcome) -> Option<Result<T, ScaleError>>,
    ) -> Result<T, ScaleError> {
        loop {
            self.check_cancel()?;
            self.flush()?;
            while let Some(outcome) = self.core_mut()?.poll_outcome() {
                if let Some(result) = want(outcome) {
                    return result;
                }
            }
            self.read_once()?;
        }
    }

    fn flush(&mut self) -> Result<(), ScaleError> {
        let epoch = self.epoch;
        let Self { link, core, cancel, .. } = self;
        let core = core.as_mut().map_err(|e| ScaleError::Settings(e.clone()))?;
        while let Some(bytes) = core.poll_transmit() {
            let deadline = core.poll_timeout().unwrap_or(f64::INFINITY);
            let give_up = || {
                cancel.as_ref().is_some_and(|f| f.load(Ordering::Relaxed)) || epoch.elapsed().as_secs_f64() >= deadline
            };
            if let Err(e) = write_patiently(link, &bytes, give_up) {
                core.connection_lost(LinkCause::io(e.kind(), e.to_string()));
                return Err(ScaleError::Io(e.to_string()));
            }
        }
        Ok(())
    }

    /// One read of the link, fed to the core, then the clock.
    fn read_once(&mut self) -> Result<(), ScaleError> {
        let mut buf = [0u8; 512];
        let result = self.link.read(&mut buf);
        let now = self.now();
        let core = self.core_mut()?;
        match result {
            Ok(0) => {
                core.connection_lost(LinkCause::Closed);
                return Err(ScaleError::Disconnected);
            }
            Ok(n) => core.handle_input(&buf[..n], now),
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => {
                // a link that does not wait: do not spin
                let wait_s = core.poll_timeout().map_or(0.001, |t| (t - now).clamp(0.0, 0.001));
                std::thread::sleep(Duration::from_secs_f64(wait_s));
            }
            Err(e) if is_retry(&e) => {}
            Err(e) => {
                core.connection_lost(LinkCause::io(e.kind(), e.to_string()));
                return Err(ScaleError::Io(e.to_string()));
            }
        }
        let now = self.now();
        self.core_mut()?.handle_timeout(now);
        Ok(())
    }
}

// ------------------------------------------------------------------------------------
// The threaded shell
// ------------------------------------------------------------------------------------

/// Opens a link for the client's worker.
pub type Opener = Box<dyn FnMut() -> io::Result<Box<dyn Link>> + Send>;

struct Shared {
    stop: AtomicBool,
    state: Mutex<(LinkPhase, String)>,
}

impl Shared {
    fn set(&self, phase: LinkPhase, s: String) {
        match self.state.lock() {
            Ok(mut g) => *g = (phase, s),
            Err(p) => *p.into_inner() = (phase, s),
        }
    }

    fn state(&self) -> String {
        match self.state.lock() {
            Ok(g) => g.1.clone(),
            Err(p) => p.into_inner().1.clone(),
        }
    }

    fn phase(&self) -> LinkPhase {
        match self.state.lock() {
            Ok(g) => g.0,
            Err(p) => p.into_inner().0,
        }
    }

    fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }
}

/// Opens `endpoint` with reads that give up after `poll_read_timeout_s`.
fn opener_of(endpoint: Endpoint, poll_read_timeout_s: f64) -> Opener {
    Box::new(move || {
        let timeout = Duration::try_from_secs_f64(poll_read_timeout_s).map_err(|e| {
            io::Error::new(io::ErrorKind::InvalidInput, format!("poll_read_timeout_s {poll_read_timeout_s}: {e}"))
        })?;
        link::open(&endpoint, timeout)
    })
}

/// The threaded scale client: a worker thread owns the link and a [`ScaleCore`], carries
/// [`ScaleCommand`]s to it and reports its [`ScaleEvent`]s.
///
/// The worker connects (retrying every `reconnect_interval_s`), lets the core identify
/// the scale (`Connected`), then loops: take the commands sent, write what the core
/// transmits, read the link (blocking up to `poll_read_timeout_s`), feed the bytes and
/// the clock to the core. When the link is lost (or the core drops it) it reports
/// `Disconnected` once and reconnects after `reconnect_interval_s`. A command given while
/// not connected is answered with `Error { "scale not connected" }`. A panic inside the
/// worker becomes `Error` for every pending command and `Disconnected` (if connected);
/// the worker then refuses every command, saying so. Dropping the client stops and joins
/// the worker (within about one `poll_read_timeout_s`).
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
        Self::spawn_inner(opener_of(endpoint, settings.poll_read_timeout_s), description, settings, None)
    }

    /// A client whose worker opens its links with `opener` (tests); `description` names
    /// the scale in [`ScaleClient::describe`]. The links' reads must give up after about
    /// `poll_read_timeout_s`.
    pub fn spawn_with(opener: Opener, description: String, settings: ScaleSettings) -> ScaleClient {
        Self::spawn_inner(opener, description, settings, None)
    }

    /// [`Self::spawn`] for a session at `time_scale` (session seconds per wall second): a
    /// scale that declares another time scale is refused ([`ScaleCore::expect_time_scale`]),
    /// and the driver's command timeouts are in session seconds (divided by `time_scale` on
    /// the wall clock), so that they compare with the session's deadlines at any pace.
    pub fn spawn_expecting(endpoint: Endpoint, settings: ScaleSettings, time_scale: f64) -> ScaleClient {
        let description = endpoint.to_string();
        let opener = opener_of(endpoint, settings.poll_read_timeout_s);
        Self::spawn_inner(opener, description, settings.at_time_scale(time_scale), Some(time_scale))
    }

    fn spawn_inner(
        opener: Opener,
        description: String,
        settings: ScaleSettings,
        time_scale: Option<f64>,
    ) -> ScaleClient {
        let (commands, commands_rx) = mpsc::channel();
        let (events_tx, events) = mpsc::channel();
        let shared = Arc::new(Shared {
            stop: AtomicBool::new(false),
            state: Mutex::new((LinkPhase::Connecting, "starting".into())),
        });
        let worker = Worker {
            opener,
            settings,
            core: ScaleCore::new(settings).map(|mut core| {
                if let Some(t) = time_scale {
                    core.expect_time_scale(t);
                }
                core
            }),
            commands: commands_rx,
            events: events_tx.clone(),
            shared: Arc::clone(&shared),
            epoch: Instant::now(),
        };
        let spawned = std::thread::Builder::new().name("pourlab-scale".into()).spawn(move || worker.run());
        let worker = match spawned {
            Ok(handle) => Some(handle),
            Err(e) => {
                shared.set(LinkPhase::NotStarted, format!("worker thread could not start: {e}"));
                None
            }
        };
        ScaleClient { commands, events, events_tx, shared, description, worker }
    }

    /// Queues `cmd`; its reply comes as an event.
    pub fn send(&self, cmd: &ScaleCommand) {
        if self.commands.send(cmd.clone()).is_err() || self.worker.is_none() {
            let message = format!("scale worker stopped ({})", self.shared.state());
            let _ = self.events_tx.send(ScaleEvent::Error { id: command_id(cmd), message });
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

    /// Where the link is, as the worker last published it.
    pub fn phase(&self) -> LinkPhase {
        self.shared.phase()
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

fn command_id(cmd: &ScaleCommand) -> RequestId {
    match cmd {
        ScaleCommand::Tare { id } | ScaleCommand::Read { id, .. } => *id,
    }
}

struct Worker {
    opener: Opener,
    settings: ScaleSettings,
    core: Result<ScaleCore, ScaleSettingsError>,
    commands: Receiver<ScaleCommand>,
    events: Sender<ScaleEvent>,
    shared: Arc<Shared>,
    epoch: Instant,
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

    fn now(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }

    fn run(mut self) {
        let result = catch_unwind(AssertUnwindSafe(|| self.body()));
        if let Err(payload) = result {
            let what = crate::panic_text(payload.as_ref());
            self.after_panic(&what);
        }
    }

    /// The worker panicked: every pending command ends with `Error`, a reported
    /// connection with `Disconnected`; then every command is refused until the client is
    /// dropped. The core may be half-way through an update: only its pending ids and its
    /// link state are read.
    fn after_panic(&mut self, what: &str) {
        let (pending, was_up) = match &self.core {
            Ok(core) => (core.pending_ids(), core.announced()),
            Err(_) => (Vec::new(), false),
        };
        let message = format!("scale worker panicked ({what}); the command's outcome is unknown");
        for id in pending {
            self.emit(ScaleEvent::Error { id, message: message.clone() });
        }
        if was_up {
            self.emit(ScaleEvent::Disconnected { cause: LinkCause::DriverFailed { message: what.into() } });
        }
        self.shared.set(LinkPhase::Stopped, format!("worker stopped: it panicked ({what})"));
        self.refuse_until(None, &format!("scale worker stopped: it panicked ({what})"));
    }

    fn body(&mut self) {
        if let Err(e) = &self.core {
            let e = e.clone();
            self.shared.set(LinkPhase::NotStarted, format!("not started: {e}"));
            self.refuse_until(None, &format!("scale settings are invalid: {e}"));
            return;
        }
        // validated: in RECONNECT_RANGE_S
        let interval = Duration::from_secs_f64(self.settings.reconnect_interval_s);
        let mut first = true;
        while !self.shared.stopped() {
            if !first && !self.refuse_until(Some(Instant::now() + interval), "scale not connected") {
                return;
            }
            first = false;
            self.shared.set(LinkPhase::Connecting, "connecting".into());
            match (self.opener)() {
                Ok(link) => {
                    if let Ended::Stop = self.serve(link) {
                        return;
                    }
                }
                Err(e) => self.shared.set(
                    LinkPhase::Down,
                    format!("not connected: {e} (retrying every {} s)", self.settings.reconnect_interval_s),
                ),
            }
        }
    }

    /// Answers commands with `message` until `until` (or forever); false when told to
    /// stop.
    fn refuse_until(&self, until: Option<Instant>, message: &str) -> bool {
        // the settings may be the invalid ones this loop refuses for
        let poll_s = self.settings.poll_read_timeout_s;
        let poll = Duration::from_secs_f64(if POLL_READ_RANGE_S.contains(&poll_s) { poll_s } else { 0.02 });
        loop {
            if self.shared.stopped() {
                return false;
            }
            if until.is_some_and(|t| Instant::now() >= t) {
                return true;
            }
            match self.commands.recv_timeout(poll) {
                Ok(cmd) => self.emit(ScaleEvent::Error { id: command_id(&cmd), message: message.to_string() }),
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => return false,
            }
        }
    }

    /// Pumps one connection until it ends.
    fn serve(&mut self, mut link: Box<dyn Link>) -> Ended {
        let now = self.now();
        let Ok(core) = self.core.as_mut() else { return Ended::Stop };
        core.connected(now);
        let poll_s = self.settings.poll_read_timeout_s;
        let mut buf = [0u8; 512];
        loop {
            if self.shared.stopped() {
                return Ended::Stop;
            }
            loop {
                match self.commands.try_recv() {
                    Ok(cmd) => {
                        let now = self.now();
                        if let Ok(core) = self.core.as_mut() {
                            core.command(&cmd, now);
                        }
                    }
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => return Ended::Stop,
                }
            }
            self.flush(&mut link);
            if let Some(ended) = self.publish() {
                return ended;
            }
            let started = Instant::now();
            let read = link.read(&mut buf);
            let now = self.now();
            let Ok(core) = self.core.as_mut() else { return Ended::Stop };
            match read {
                Ok(0) => core.connection_lost(LinkCause::Closed),
                Ok(n) => core.handle_input(&buf[..n], now),
                Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => {
                    // a link that returns at once: sleep until the next deadline, at most one poll
                    if started.elapsed().as_secs_f64() < poll_s / 2.0 {
                        let wait_s = core.poll_timeout().map_or(poll_s, |t| (t - now).clamp(0.0, poll_s));
                        std::thread::sleep(Duration::from_secs_f64(wait_s));
                    }
                }
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => core.connection_lost(LinkCause::io(e.kind(), e.to_string())),
            }
            let now = self.now();
            if let Ok(core) = self.core.as_mut() {
                core.handle_timeout(now);
            }
        }
    }

    /// Writes everything the core transmits; a write that fails or stalls past the
    /// deadline in flight loses the link.
    fn flush(&mut self, link: &mut Box<dyn Link>) {
        let epoch = self.epoch;
        let shared = Arc::clone(&self.shared);
        let Ok(core) = self.core.as_mut() else { return };
        while let Some(bytes) = core.poll_transmit() {
            let deadline = core.poll_timeout().unwrap_or(f64::INFINITY);
            let give_up = || shared.stopped() || epoch.elapsed().as_secs_f64() >= deadline;
            if let Err(e) = write_patiently(link, &bytes, give_up) {
                core.connection_lost(LinkCause::io(e.kind(), format!("cannot write: {e}")));
                return;
            }
        }
    }

    /// Forwards events and refreshes the state line; `Some` when the connection is over.
    fn publish(&mut self) -> Option<Ended> {
        let Ok(core) = self.core.as_mut() else { return Some(Ended::Stop) };
        let mut events = Vec::new();
        while let Some(ev) = core.poll_event() {
            events.push(ev);
        }
        let close = core.poll_close();
        let state = status(core, close.as_deref());
        let phase = match core.link_state() {
            ScaleLink::Down if core.refused().is_some() => LinkPhase::Stopped,
            ScaleLink::Down => LinkPhase::Down,
            ScaleLink::Identifying => LinkPhase::Connecting,
            ScaleLink::Up => LinkPhase::Up,
        };
        let down = core.link_state() == ScaleLink::Down;
        // the state first: whoever gets an event sees the state that goes with it
        self.shared.set(phase, state);
        for ev in events {
            self.emit(ev);
        }
        down.then_some(Ended::LinkLost)
    }
}

/// The state line of a connection.
fn status(core: &ScaleCore, close: Option<&str>) -> String {
    let st = core.stats();
    let counters = if st.discarded > 0 || st.timeouts > 0 || st.resyncs > 0 {
        format!(
            "; {} timeouts, {} stray lines discarded (last `{}`), {} resyncs",
            st.timeouts,
            st.discarded,
            st.last_discarded.as_deref().unwrap_or(""),
            st.resyncs
        )
    } else {
        String::new()
    };
    let device = core.device().unwrap_or("");
    match (core.link_state(), close) {
        (_, Some(why)) => format!("not connected: {why}{counters}"),
        (ScaleLink::Up, None) => format!("connected — {device}{counters}"),
        (ScaleLink::Identifying, None) => "identifying the scale".into(),
        (ScaleLink::Down, None) => {
            format!("not connected: {}{counters}", core.last_problem().unwrap_or("no connection"))
        }
    }
}
