//! # pourlab-hardware
//!
//! The shells around the core's sans-IO session ([`pourlab::session::Session`]): they read
//! the clock, carry the session's commands to the devices and feed the devices' replies
//! back in.
//!
//! * [`devices`] — the [`Devices`](devices::Devices) trait every device set implements: the
//!   core's in-process simulated robot and scale, and the real drivers below.
//! * [`link`] — byte links to devices: TCP and serial ports (`tcp://…`, `serial://…`).
//! * [`framing`] — the one line framer of both protocols (endings, cap, alphabet).
//! * [`mtsics`] / [`scale`] — the Mettler-Toledo MT-SICS subset: line framing and reply
//!   parsing, and the scale driver (one command in flight, timeouts, resynchronised with
//!   `I4` after a timeout or a stray line).
//! * [`bridge`] / [`robot`] — the PA-10 bridge line protocol (`hardware/PROTOCOL.md`) and
//!   its client, which re-checks every trajectory against the hardware config's limits
//!   (the second line of defence) before a byte is sent.
//! * [`config`] — the hardware config file: limits and device settings.
//! * [`faults`], [`bench`](mod@bench), [`sim_scale`], [`sim_bridge`], [`simulators`] — device simulators
//!   that speak the same protocols on loopback (and a pseudo-terminal), backed by the
//!   pouring model, with fault injection.
//! * [`storage`] — where session files go: atomic writes to disk, or memory for tests.
//! * [`runner`] — the one wall-clock runner: owns a session and its devices on a worker
//!   thread, autosaves, and talks to any front end (CLI, GUI, TUI) over channels —
//!   operator events in, revision-stamped view snapshots out with latest-value semantics.
//!
//! ## What this crate does not do
//!
//! It makes no decision of its own about the session: every transition, every check and
//! every number a UI shows comes from the core. Its own checks (the robot client's second
//! line of defence) only ever refuse. The software e-stop it forwards is an extra
//! protective stop, not a substitute for the arm's hard-wired e-stop.

pub mod bench;
pub mod bridge;
pub mod config;
pub mod devices;
pub mod faults;
pub mod framing;
pub mod link;
pub mod mtsics;
pub mod robot;
pub mod runner;
pub mod scale;
pub mod sim_bridge;
pub mod sim_scale;
pub mod simulators;
pub mod storage;

/// Name of the crate, so that the binary can report which hardware layer it links.
pub const CRATE: &str = "pourlab-hardware";

/// The message of a panic's payload (what the device threads report when one fails, and
/// what the binary's panic hook prints).
pub fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".into()
    }
}

/// The time scale a simulator declares as the last token of its self-description (the
/// bridge's `WELCOME` text, the scale's `I2` reply): `time-scale=10`; 1 (real time) if it
/// declares none or an unreadable one.
pub fn declared_time_scale(text: &str) -> f64 {
    text.split_whitespace()
        .last()
        .and_then(|t| t.strip_prefix("time-scale="))
        .and_then(|v| v.parse::<f64>().ok())
        .filter(|v| v.is_finite() && *v > 0.0)
        .unwrap_or(1.0)
}
