//! Named deadlines, after quinn-proto's `connection/timer.rs`: one enum of what a
//! deadline is for and a small table of them. `poll_deadline` is the earliest; when it
//! passes, the machine asks which kinds expired.

use serde::{Deserialize, Serialize};

/// What a deadline is for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Timer {
    /// The scale's answer to a tare.
    Tare,
    /// The bridge accepting an upload.
    Upload,
    /// The end of a motion (its duration plus a margin).
    Motion,
    /// The bridge confirming a stop.
    Stop,
    /// Drips settling after the motion, before the reading.
    Settle,
    /// The scale's answer to a reading request.
    Reading,
    /// The arm becoming ready while a trial waits for it (`timeouts.arm_ready_s`).
    Arm,
}

impl Timer {
    /// Every kind, in a fixed order (ties resolve in this order).
    pub const ALL: [Timer; 7] =
        [Timer::Stop, Timer::Tare, Timer::Upload, Timer::Motion, Timer::Settle, Timer::Reading, Timer::Arm];

    fn slot(self) -> usize {
        match self {
            Timer::Stop => 0,
            Timer::Tare => 1,
            Timer::Upload => 2,
            Timer::Motion => 3,
            Timer::Settle => 4,
            Timer::Reading => 5,
            Timer::Arm => 6,
        }
    }
}

/// The session's deadlines (session time, s).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimerTable {
    at_s: [Option<f64>; 7],
}

impl TimerTable {
    /// Sets `timer` to expire at `at_s`.
    pub fn set(&mut self, timer: Timer, at_s: f64) {
        self.at_s[timer.slot()] = Some(at_s);
    }

    /// Unsets `timer`, so it never expires; stopping one that is not set does nothing.
    pub fn stop(&mut self, timer: Timer) {
        self.at_s[timer.slot()] = None;
    }

    /// Unsets all seven timers; [`TimerTable::next`] is then `None`.
    pub fn clear(&mut self) {
        self.at_s = [None; 7];
    }

    /// When `timer` expires, if set.
    pub fn get(&self, timer: Timer) -> Option<f64> {
        self.at_s[timer.slot()]
    }

    /// The earliest deadline and its kind.
    pub fn next(&self) -> Option<(Timer, f64)> {
        Timer::ALL.into_iter().filter_map(|t| self.get(t).map(|at| (t, at))).min_by(|a, b| a.1.total_cmp(&b.1))
    }

    /// The earliest timer that has expired at `now_s`.
    pub fn expired(&self, now_s: f64) -> Option<Timer> {
        self.next().filter(|(_, at)| *at <= now_s).map(|(t, _)| t)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn earliest_wins_and_expiry_is_by_time() {
        let mut t = TimerTable::default();
        assert_eq!(t.next(), None);
        t.set(Timer::Motion, 10.0);
        t.set(Timer::Stop, 4.0);
        assert_eq!(t.next(), Some((Timer::Stop, 4.0)));
        assert_eq!(t.expired(3.9), None);
        assert_eq!(t.expired(4.0), Some(Timer::Stop));
        t.stop(Timer::Stop);
        assert_eq!(t.expired(20.0), Some(Timer::Motion));
        t.clear();
        assert_eq!(t.next(), None);
    }
}
