//! # pourlab-hardware
//!
//! The shells around the core's sans-IO session ([`pourlab::session::Session`]): they read
//! the clock, carry the session's commands to the devices and feed the devices' replies
//! back in.
//!
//! * [`devices`] — the [`Devices`](devices::Devices) trait every device set implements (the
//!   core's simulated robot and scale now; the MT-SICS scale driver and the PA-10 bridge
//!   client with the hardware issue).
//! * [`storage`] — where session files go: atomic writes to disk, or memory for tests.
//! * [`runner`] — the one wall-clock runner: owns a session and its devices on a worker
//!   thread, autosaves, and talks to any front end (CLI, GUI, TUI) over channels —
//!   operator events in, revision-stamped view snapshots out with latest-value semantics.
//!
//! ## What this crate does not do
//!
//! It makes no decision of its own: every transition, every check and every number a UI
//! shows comes from the core. The software e-stop it forwards is an extra protective stop,
//! not a substitute for the arm's hard-wired e-stop. The drivers for the real scale and
//! arm bridge are not here yet (the hardware issue).

pub mod devices;
pub mod runner;
pub mod storage;

/// Name of the crate, so that the binary can report which hardware layer it links.
pub const CRATE: &str = "pourlab-hardware";
