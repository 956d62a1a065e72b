//! The device set a runner drives.

use pourlab::session::protocol::{Command, Event};
use pourlab::session::sim::SimDevices;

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
