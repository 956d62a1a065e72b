//! The real-robot session: a sans-IO state machine in the style of quinn-proto.
//!
//! [`Session`] runs the combined goal + shape learner trial by trial against a robot and
//! a scale it never touches: the shell feeds it [`Event`]s with the current time
//! (`handle(event, now_s)`), carries out the [`Command`]s it emits (`poll_command`), and
//! calls `handle(Event::Deadline, now_s)` once `poll_deadline` has passed. There is no
//! I/O, no clock and no thread in here; drivers (`pourlab-hardware`), the headless runner
//! and the UIs are thin shells around it.
//!
//! * [`config`] — everything a session is configured with (saved inside its file).
//! * [`record`] — what is recorded: every trial, raw reading, decision and fault.
//! * [`machine`] — the state machine itself, with the tilt check and reading validation.
//! * [`file`](mod@file) — the RON session file: format version, migration, errors with line/column.
//! * [`sim`] — simulated devices (pouring model, scale noise, false zeros) and a harness
//!   that pumps commands and events between a session and them, as quinn's test `Pair`.
//! * [`replay`] — a timeline over a saved session for the GUI/TUI.

pub mod config;
pub mod file;
pub mod machine;
pub mod record;
pub mod replay;
pub mod sim;

pub use config::SessionConfig;
pub use machine::{Command, Event, OperatorEvent, Prompt, RobotEvent, ScaleEvent, Session, SessionError, State};
