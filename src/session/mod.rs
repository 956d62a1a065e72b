//! The real-robot session: a sans-IO state machine in the style of quinn-proto.
//!
//! [`Session`] runs the combined goal + shape learner trial by trial against a robot and
//! a scale it never touches: the shell feeds it [`Event`]s with the current time
//! (`handle(event, now_s)`), carries out the [`Command`]s it emits (`poll_command`), and
//! calls `handle(Event::Deadline, now_s)` once `poll_deadline` has passed. There is no
//! I/O, no clock and no thread in here; drivers and the wall-clock runner
//! (`pourlab-hardware`) and the UIs are thin shells around it.
//!
//! Laid out like quinn-proto's connection, each file answers one question:
//!
//! * [`protocol`] — what comes in and goes out: events, commands by destination, request
//!   and prompt ids, operator actions.
//! * [`fault`] — the closed set of fault kinds and which may be retried without a person.
//! * [`timer`] — the named deadlines.
//! * [`safety`] — the gate: only a [`SafeTrajectory`](safety::SafeTrajectory) can be uploaded.
//! * [`machine`] — the state machine (`handle`, `poll_command`, `poll_deadline`, `actions`).
//! * [`status`] — what the session reports of itself: its state, the devices, its log.
//! * [`view`] — the view model both UIs draw ([`Session::view`]).
//! * [`trajectory`] — trajectories of trials and the pouring model's prediction of them.
//! * [`config`] — everything a session is configured with (saved inside its file).
//! * [`record`] — what is recorded: every trial, raw reading, decision and fault.
//! * [`file`](mod@file) — the RON session file: format version, migration, errors with line/column.
//! * [`replay`] — the same view for trial n of a saved session.
//! * [`sim`] — simulated devices (pouring model, scale noise, false zeros) and a harness
//!   that pumps commands and events between a session and them in virtual time, as
//!   quinn's test `Pair`.

pub mod config;
pub mod fault;
pub mod field;
pub mod file;
pub mod machine;
pub mod protocol;
pub mod record;
pub mod replay;
pub mod safety;
pub mod sim;
pub mod status;
pub mod timer;
pub mod trajectory;
pub mod view;

pub use config::SessionConfig;
pub use fault::FaultKind;
pub use machine::{Session, SessionError, State};
pub use protocol::{
    Action, Answer, Command, Event, Notice, OperatorEvent, Prompt, PromptId, PromptKind, RequestId, RobotCommand,
    RobotEvent, ScaleCommand, ScaleEvent, ShellEvent,
};
pub use view::SessionView;
