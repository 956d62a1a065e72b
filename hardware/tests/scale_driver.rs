//! The MT-SICS scale driver: the sans-IO [`ScaleCore`] against scripted byte streams in
//! virtual time (no sleeps), the parsers and the core under random input, the blocking
//! [`ScaleDriver`] over an in-memory link, and the threaded client against the scale
//! simulator on loopback TCP.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use pourlab::session::fault::LinkCause;
use pourlab::session::protocol::{ReadMode, RequestId, ScaleCommand, ScaleEvent};
use pourlab_hardware::bench::Bench;
use pourlab_hardware::faults::FaultSpec;
use pourlab_hardware::link::{Endpoint, Link};
use pourlab_hardware::mtsics::{LineReader, Reply, parse_reply};
use pourlab_hardware::scale::{
    ScaleClient, ScaleCore, ScaleDriver, ScaleError, ScaleLink, ScaleOp, ScaleOutcome, ScaleSettings, TareState, Weight,
};
use pourlab_hardware::sim_scale::{SCALE_FAULTS, ScaleSim, ScaleSimServer, serve_scale_tcp};
use proptest::prelude::*;

// ---------------------------------------------------------------- a core in virtual time

fn fast() -> ScaleSettings {
    ScaleSettings {
        stable_timeout_s: 0.3,
        immediate_timeout_s: 0.2,
        tare_timeout_s: 0.4,
        identify_timeout_s: 0.5,
        resync_timeout_s: 0.25,
        reconnect_interval_s: 0.1,
        poll_read_timeout_s: 0.02,
    }
}

/// A core, the virtual clock, and what it wrote and reported: every call drains the
/// core's transmit queue into `sent` (the bytes leave at once) and its outcomes, stamped
/// with the virtual time they came at, into `log`.
struct Wire {
    core: ScaleCore,
    now: f64,
    sent: String,
    log: Vec<(f64, ScaleOutcome)>,
    next_id: u64,
}

impl Wire {
    fn new(settings: ScaleSettings) -> Self {
        Wire { core: ScaleCore::new(settings).unwrap(), now: 0.0, sent: String::new(), log: Vec::new(), next_id: 1 }
    }

    /// Connected and identified as SN 1234 (XS205 220 g), not tared, wire cleared.
    fn up(settings: ScaleSettings) -> Self {
        let mut w = Self::new(settings);
        w.core.connected(0.0);
        w.drain();
        w.input(b"I4 A \"1234\"\r\n");
        w.input(b"I2 A \"XS205 220 g\"\r\n");
        assert_eq!(w.events(), [ScaleEvent::Connected { device: "MT-SICS scale SN 1234 (XS205 220 g)".into() }]);
        assert_eq!(w.take_sent(), "@\r\nI2\r\n");
        assert!(w.core.in_sync());
        w
    }

    /// Up and tared (`T S 150.00 g`), wire and events cleared.
    fn tared(settings: ScaleSettings) -> Self {
        let mut w = Self::up(settings);
        let id = w.tare();
        w.input(b"T S 150.00 g\r\n");
        assert_eq!(w.events(), [ScaleEvent::Tared { id, tare_g: 150.0 }]);
        assert_eq!(w.take_sent(), "T\r\n");
        w
    }

    fn drain(&mut self) {
        while let Some(bytes) = self.core.poll_transmit() {
            self.sent.push_str(std::str::from_utf8(&bytes).unwrap());
        }
        while let Some(o) = self.core.poll_outcome() {
            self.log.push((self.now, o));
        }
    }

    fn outcomes(&mut self) -> Vec<ScaleOutcome> {
        self.drain();
        std::mem::take(&mut self.log).into_iter().map(|(_, o)| o).collect()
    }

    /// The events so far, with the virtual time each came at.
    fn timed_events(&mut self) -> Vec<(f64, ScaleEvent)> {
        self.drain();
        std::mem::take(&mut self.log).into_iter().filter_map(|(t, o)| o.to_event().map(|e| (t, e))).collect()
    }

    /// Lets virtual time pass to `t`, stopping at every deadline on the way.
    fn at(&mut self, t: f64) {
        assert!(t >= self.now);
        while let Some(deadline) = self.core.poll_timeout().filter(|d| *d <= t) {
            self.now = deadline.max(self.now);
            self.core.handle_timeout(self.now);
            self.drain();
        }
        self.now = t;
        self.core.handle_timeout(t);
        self.drain();
    }

    fn after(&mut self, dt: f64) {
        self.at(self.now + dt);
    }

    fn input(&mut self, bytes: &[u8]) {
        self.core.handle_input(bytes, self.now);
        self.drain();
    }

    fn id(&mut self) -> RequestId {
        self.next_id += 1;
        RequestId(self.next_id - 1)
    }

    fn tare(&mut self) -> RequestId {
        let id = self.id();
        self.core.command(&ScaleCommand::Tare { id }, self.now);
        self.drain();
        id
    }

    fn read(&mut self, mode: ReadMode) -> RequestId {
        let id = self.id();
        self.core.command(&ScaleCommand::Read { id, mode }, self.now);
        self.drain();
        id
    }

    fn events(&mut self) -> Vec<ScaleEvent> {
        self.timed_events().into_iter().map(|(_, e)| e).collect()
    }

    /// The one event pending, which must answer `id`.
    fn event(&mut self, id: RequestId) -> ScaleEvent {
        let events = self.events();
        assert_eq!(events.len(), 1, "{events:?}");
        let e = events.into_iter().next().unwrap();
        match &e {
            ScaleEvent::Tared { id: got, .. }
            | ScaleEvent::Reading { id: got, .. }
            | ScaleEvent::OutOfRange { id: got, .. }
            | ScaleEvent::Error { id: got, .. }
            | ScaleEvent::Timeout { id: got } => assert_eq!(*got, id, "{e:?}"),
            other => panic!("not an answer: {other:?}"),
        }
        e
    }

    fn grams(&mut self, id: RequestId) -> f64 {
        match self.event(id) {
            ScaleEvent::Reading { grams, .. } => grams,
            other => panic!("expected a reading, got {other:?}"),
        }
    }

    fn error(&mut self, id: RequestId) -> String {
        match self.event(id) {
            ScaleEvent::Error { message, .. } => message,
            other => panic!("expected an error, got {other:?}"),
        }
    }

    fn take_sent(&mut self) -> String {
        std::mem::take(&mut self.sent)
    }

    fn discarded(&self) -> usize {
        self.core.stats().discarded
    }
}

fn reading(id: RequestId, grams: f64, stable: bool, mode: ReadMode) -> ScaleEvent {
    ScaleEvent::Reading { id, grams, stable, mode }
}

// ---------------------------------------------------------------- the core

#[test]
fn sends_crlf_commands_and_maps_the_replies() {
    let mut w = Wire::up(fast());
    let t = w.tare();
    w.input(b"T S     152.00 g\r\n");
    assert_eq!(w.event(t), ScaleEvent::Tared { id: t, tare_g: 152.0 });
    let s = w.read(ReadMode::Stable);
    w.input(b"S S      10.50 g\r\n");
    assert_eq!(w.event(s), reading(s, 10.5, true, ReadMode::Stable));
    let si = w.read(ReadMode::Immediate);
    w.input(b"S D       3.25 g\r\n");
    assert_eq!(w.event(si), reading(si, 3.25, false, ReadMode::Immediate));
    w.core.submit(RequestId(99), ScaleOp::Zero, w.now);
    w.drain();
    w.input(b"Z A\r\n");
    match w.outcomes().pop() {
        Some(ScaleOutcome::Done { id: RequestId(99), op: ScaleOp::Zero, result: Ok(_) }) => {}
        other => panic!("{other:?}"),
    }
    let s = w.read(ReadMode::Stable);
    w.input(b"S S       0.00 g\r\n");
    assert_eq!(w.grams(s), 0.0);
    assert_eq!(w.take_sent(), "T\r\nS\r\nSI\r\nZ\r\nS\r\n");
    assert_eq!(w.discarded(), 0);
    assert!(w.core.in_sync());
    assert_eq!(w.core.serial(), Some("1234"));
    assert_eq!(w.core.poll_timeout(), None, "nothing in flight");
}

#[test]
fn identify_accepts_the_at_reply_and_keeps_the_serial_when_i2_fails() {
    // `@ A` and `ES` to I2
    let mut w = Wire::new(fast());
    w.core.connected(0.0);
    w.drain();
    w.input(b"@ A \"B0123\"\r\n");
    w.input(b"ES\r\n");
    assert_eq!(w.events(), [ScaleEvent::Connected { device: "MT-SICS scale SN B0123".into() }]);
    assert!(w.core.in_sync(), "`ES` answered I2: in order");

    // I2 unanswered: connected at its deadline, but out of sync (its reply may be late)
    let mut w = Wire::new(fast());
    w.core.connected(0.0);
    w.drain();
    w.input(b"I4 A \"B0123\"\r\n");
    assert_eq!(w.core.poll_timeout(), Some(0.5));
    w.at(0.49);
    assert!(w.events().is_empty());
    w.at(0.5);
    assert_eq!(w.events(), [ScaleEvent::Connected { device: "MT-SICS scale SN B0123".into() }]);
    assert!(!w.core.in_sync());
    assert_eq!(w.take_sent(), "@\r\nI2\r\n");
    let t = w.tare();
    assert_eq!(w.take_sent(), "I4\r\n", "the marker first");
    w.input(b"I2 A \"late\"\r\nI4 A \"B0123\"\r\n");
    assert_eq!(w.take_sent(), "T\r\n");
    w.input(b"T S 1.00 g\r\n");
    assert_eq!(w.event(t), ScaleEvent::Tared { id: t, tare_g: 1.0 });

    // `@` refused or unanswered: not connected, and the core asks to close the link
    let mut w = Wire::new(fast());
    w.core.connected(0.0);
    w.drain();
    w.input(b"ES\r\n");
    assert!(matches!(w.outcomes()[..], [ScaleOutcome::NotIdentified(ScaleError::Device { .. })]));
    assert!(w.core.poll_close().unwrap().contains("identifying the scale failed"));
    assert_eq!(w.core.link_state(), ScaleLink::Down);
    let mut w = Wire::new(fast());
    w.core.connected(0.0);
    w.at(0.5);
    assert!(matches!(w.outcomes()[..], [ScaleOutcome::NotIdentified(ScaleError::Timeout { .. })]));
    assert!(w.core.poll_close().unwrap().contains("`@`"));
    w.core.connection_lost(LinkCause::Closed);
    assert!(w.events().is_empty(), "no Connected, so no Disconnected");
}

#[test]
fn a_reply_split_mid_line_across_reads_is_one_line() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    for chunk in [&b"S S   1"[..], b"2.5", b"0 g\r", b"\n"] {
        w.after(0.01);
        w.input(chunk);
    }
    assert_eq!(w.grams(s), 12.5);
    assert_eq!(w.discarded(), 0);
    assert!(w.core.in_sync());
}

#[test]
fn cr_only_and_lf_only_endings_and_a_crlf_split_across_reads() {
    let mut w = Wire::tared(fast());
    for (bytes, want) in [(&b"S S 1.00 g\r"[..], 1.0), (b"S S 2.00 g\n", 2.0), (b"S S 3.00 g\r", 3.0)] {
        let s = w.read(ReadMode::Stable);
        w.input(bytes);
        assert_eq!(w.grams(s), want);
    }
    // the LF after the last CR is no line, and no reason to resynchronise
    w.input(b"\n");
    let s = w.read(ReadMode::Stable);
    w.input(b"S S 4.00 g\r\n");
    assert_eq!(w.grams(s), 4.0);
    assert_eq!(w.take_sent(), "S\r\nS\r\nS\r\nS\r\n");
    assert_eq!(w.discarded(), 0);
}

#[test]
fn garbage_lines_are_discarded_and_a_garbled_reply_is_malformed() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.input(b"\xff\xfe noise\r\n#!junk\r\nS S 7.00 g\r\n");
    assert_eq!(w.grams(s), 7.0);
    assert_eq!((w.discarded(), w.core.stats().unreadable), (2, 1));
    assert!(!w.core.in_sync(), "the scale sent lines that fit nothing");
    let s = w.read(ReadMode::Stable);
    assert_eq!(w.take_sent(), "S\r\nI4\r\n");
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"S S 1\xff2.00 g\r\n");
    let e = w.error(s);
    assert!(e.contains("S S 1\\xff2.00 g") && e.contains("ASCII"), "{e}");
    assert!(w.core.in_sync(), "a garbled reply still answered its command");
    let s = w.read(ReadMode::Stable);
    w.input(b"S S 8.00 g\r\n");
    assert_eq!(w.grams(s), 8.0);
    assert_eq!(w.take_sent(), "S\r\nS\r\n");
}

#[test]
fn an_overlong_line_is_refused_and_the_next_line_is_read() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.input(&[b"x".repeat(200), b"\r\nS S 5.00 g\r\n".to_vec()].concat());
    assert_eq!(w.grams(s), 5.0, "an overlong unrelated line is skipped");
    assert_eq!(w.discarded(), 1);
    let s = w.read(ReadMode::Stable);
    w.input(b"I4 A \"1234\"\r\n");
    w.input(&[b"S S ".to_vec(), b"1".repeat(200), b" g\r\n".to_vec()].concat());
    let e = w.error(s);
    assert!(e.contains("128"), "{e}");
    let s = w.read(ReadMode::Stable);
    w.input(b"S S 6.00 g\r\n");
    assert_eq!(w.grams(s), 6.0);
}

#[test]
fn kg_and_mg_are_converted_and_other_units_refused() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.input(b"S S     0.1234 kg\r\n");
    assert!((w.grams(s) - 123.4).abs() < 1e-9);
    let s = w.read(ReadMode::Stable);
    w.input(b"S S   2500 mg\r\n");
    assert!((w.grams(s) - 2.5).abs() < 1e-12);
    for (reply, unit) in [(&b"S S 1.00 lb\r\n"[..], "`lb`"), (b"S S 1.00\r\n", "no unit")] {
        let s = w.read(ReadMode::Stable);
        w.input(reply);
        let e = w.error(s);
        assert!(e.contains(unit), "{e}");
    }
    let t = w.tare();
    w.input(b"T S 0.1500 kg\r\n");
    match w.event(t) {
        ScaleEvent::Tared { tare_g, .. } => assert!((tare_g - 150.0).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
    assert_eq!(w.take_sent(), "S\r\nS\r\nS\r\nS\r\nT\r\n", "a refused unit answered its command: no resync");
}

#[test]
fn unsolicited_lines_are_discarded_counted_and_the_next_command_resyncs() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.input(b"K C 4\r\nS D 99.00 g\r\nT S 5.00 g\r\nS S 12.00 g\r\n");
    assert_eq!(w.grams(s), 12.0, "S never answers `S D`: a stray value");
    assert_eq!(w.discarded(), 3);
    assert_eq!(w.core.stats().last_discarded.as_deref(), Some("T S 5.00 g"));
    let s = w.read(ReadMode::Stable);
    assert_eq!(w.take_sent(), "S\r\nI4\r\n");
    w.input(b"I4 A \"1234\"\r\nS S 13.00 g\r\n");
    assert!(w.events().is_empty(), "a line that came before `S` left is not its reply");
    assert_eq!(w.take_sent(), "S\r\n");
    w.input(b"S S 14.00 g\r\n");
    assert_eq!(w.grams(s), 14.0);
    assert_eq!(w.core.stats().resyncs, 1);
}

#[test]
fn a_late_reply_is_discarded_by_the_resync_and_not_taken_as_the_next_answer() {
    // the reply to the first S comes 0.3 s after its timeout; the next S is asked at once
    let mut w = Wire::tared(ScaleSettings { resync_timeout_s: 0.5, ..fast() });
    let t0 = w.now;
    let first = w.read(ReadMode::Stable);
    w.at(t0 + 0.3);
    assert_eq!(w.event(first), ScaleEvent::Timeout { id: first });
    let second = w.read(ReadMode::Stable);
    assert_eq!(w.take_sent(), "S\r\nI4\r\n", "the marker, not `S`, goes out after a timeout");
    w.at(t0 + 0.6);
    w.input(b"S S 111.00 g\r\n");
    assert!(w.events().is_empty());
    w.input(b"I4 A \"1234\"\r\n");
    assert_eq!(w.take_sent(), "S\r\n");
    // the timeout of the second S runs from when it was sent, after the marker's reply
    let deadline = w.core.poll_timeout().unwrap();
    assert!((deadline - (t0 + 0.6 + 0.3)).abs() < 1e-9, "{deadline}");
    w.after(0.01);
    w.input(b"S S 222.00 g\r\n");
    assert_eq!(w.grams(second), 222.0);
    let st = w.core.stats();
    assert_eq!((st.discarded, st.timeouts, st.resyncs), (1, 1, 1));
    assert_eq!(st.last_discarded.as_deref(), Some("S S 111.00 g"));
}

#[test]
fn a_reply_at_its_deadline_is_too_late() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Immediate);
    w.now += 0.2;
    w.input(b"S S 1.00 g\r\n");
    assert_eq!(w.event(s), ScaleEvent::Timeout { id: s });
    assert_eq!(w.discarded(), 1);
}

#[test]
fn a_late_reply_of_another_command_arriving_during_the_next_one_is_discarded() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.after(0.3);
    assert_eq!(w.event(s), ScaleEvent::Timeout { id: s });
    let t = w.tare();
    // the late `S S` arrives during the resync, before the marker's reply
    w.input(b"S S 111.00 g\r\nI4 A \"1234\"\r\n");
    assert_eq!(w.take_sent(), "S\r\nI4\r\nT\r\n");
    assert_eq!(w.core.tare_state(), TareState::Tared, "a read timing out keeps the tare");
    w.input(b"T S 150.00 g\r\n");
    assert_eq!(w.event(t), ScaleEvent::Tared { id: t, tare_g: 150.0 });
    assert_eq!(w.core.stats().last_discarded.as_deref(), Some("S S 111.00 g"));
}

#[test]
fn a_partial_line_left_before_a_command_is_discarded() {
    let mut w = Wire::tared(fast());
    w.input(b"S S 12");
    assert!(!w.core.in_sync());
    let s = w.read(ReadMode::Stable);
    assert_eq!(w.discarded(), 1, "cleared when the marker left");
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"S S 5.00 g\r\n");
    assert_eq!(w.grams(s), 5.0);
    assert_eq!(w.take_sent(), "I4\r\nS\r\n");
}

#[test]
fn a_duplicated_reply_is_discarded_and_the_next_command_resyncs() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.input(b"S S 1.00 g\r\nS S 1.00 g\r\n");
    assert_eq!(w.grams(s), 1.0);
    let s = w.read(ReadMode::Stable);
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"S S 2.00 g\r\n");
    assert_eq!(w.grams(s), 2.0);
    w.after(0.05);
    w.input(b"S S 2.00 g\r\n");
    let s = w.read(ReadMode::Stable);
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"S S 3.00 g\r\n");
    assert_eq!(w.grams(s), 3.0);
    assert_eq!(w.discarded(), 2);
    assert_eq!(w.take_sent(), "S\r\nI4\r\nS\r\nI4\r\nS\r\n");
}

#[test]
fn busy_out_of_range_and_device_errors() {
    let mut w = Wire::tared(fast());
    fn answer(w: &mut Wire, op: Option<ReadMode>, reply: &[u8]) -> ScaleEvent {
        let id = match op {
            Some(mode) => w.read(mode),
            None => w.tare(),
        };
        w.input(reply);
        w.event(id)
    }
    match answer(&mut w, Some(ReadMode::Stable), b"S I\r\n") {
        ScaleEvent::Error { message, .. } => assert!(message.contains("S I") && message.contains("no stable weight")),
        other => panic!("{other:?}"),
    }
    assert!(matches!(
        answer(&mut w, Some(ReadMode::Stable), b"S +\r\n"),
        ScaleEvent::OutOfRange { overload: true, .. }
    ));
    assert!(matches!(
        answer(&mut w, Some(ReadMode::Immediate), b"S -\r\n"),
        ScaleEvent::OutOfRange { overload: false, .. }
    ));
    for (reply, want) in [
        (&b"ES\r\n"[..], "syntax error"),
        (b"ET\r\n", "transmission error"),
        (b"EL\r\n", "logic error"),
        (b"S S Error 10b\r\n", "hardware error 10b"),
    ] {
        match answer(&mut w, Some(ReadMode::Stable), reply) {
            ScaleEvent::Error { message, .. } => assert!(message.contains(want), "{message}"),
            other => panic!("{other:?}"),
        }
    }
    match answer(&mut w, None, b"T I\r\n") {
        ScaleEvent::Error { message, .. } => assert!(message.contains("T I"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(w.core.tare_state(), TareState::Tared, "a refused tare keeps the old one");
    assert!(matches!(answer(&mut w, None, b"T +\r\n"), ScaleEvent::OutOfRange { overload: true, .. }));
    assert!(w.core.in_sync(), "every one of them answered its command");
    assert_eq!(w.discarded(), 0);
}

#[test]
fn a_tare_that_times_out_leaves_the_tare_unknown() {
    let mut w = Wire::tared(fast());
    let t = w.tare();
    w.after(0.4);
    assert_eq!(w.event(t), ScaleEvent::Timeout { id: t });
    assert_eq!(w.core.tare_state(), TareState::NotTared);
    let s = w.read(ReadMode::Stable);
    assert!(w.error(s).contains("not been tared"));
    assert_eq!(w.take_sent(), "T\r\n", "the refused read sent nothing");
}

#[test]
fn a_power_up_banner_loses_the_tare_until_the_next_tare() {
    let mut w = Wire::tared(fast());
    // the banner just before the reply of a read
    let s = w.read(ReadMode::Stable);
    w.input(b"I4 A \"1234\"\r\nS S 160.00 g\r\n");
    let e = w.error(s);
    assert!(e.contains("restarted since the tare"), "{e}");
    let s = w.read(ReadMode::Stable);
    assert!(w.error(s).contains("restarted since the tare"), "until the next tare");
    let t = w.tare();
    assert_eq!(w.take_sent(), "S\r\nI4\r\n", "the refused read sent nothing; the tare resyncs first");
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"T S 152.00 g\r\n");
    assert_eq!(w.event(t), ScaleEvent::Tared { id: t, tare_g: 152.0 });
    let s = w.read(ReadMode::Stable);
    w.input(b"S S 8.00 g\r\n");
    assert_eq!(w.grams(s), 8.0);
    // a banner while nothing is in flight counts too
    w.input(b"I4 A \"1234\"\r\n");
    assert_eq!(w.core.tare_state(), TareState::Lost);
    let s = w.read(ReadMode::Stable);
    assert!(w.error(s).contains("restarted"));
    assert_eq!(w.core.stats().restarts, 2);
}

#[test]
fn readings_before_any_tare_are_refused() {
    let mut w = Wire::up(fast());
    assert_eq!(w.core.tare_state(), TareState::NotTared);
    let s = w.read(ReadMode::Stable);
    let e = w.error(s);
    assert!(e.contains("include the glass") && e.contains("not been tared"), "{e}");
    assert_eq!(w.take_sent(), "");
}

#[test]
fn an_unanswered_marker_times_the_command_out_and_the_next_command_tries_again() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.after(0.3);
    assert_eq!(w.event(s), ScaleEvent::Timeout { id: s });
    let start = w.now;
    let s = w.read(ReadMode::Stable);
    assert_eq!(w.core.poll_timeout(), Some(start + 0.25), "the marker's timeout");
    w.at(start + 0.25);
    assert_eq!(w.event(s), ScaleEvent::Timeout { id: s });
    let t = w.tare();
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"T S 150.00 g\r\n");
    assert_eq!(w.event(t), ScaleEvent::Tared { id: t, tare_g: 150.0 });
    assert_eq!(w.take_sent(), "S\r\nI4\r\nI4\r\nT\r\n", "one marker per command, no retries of its own");
    let st = w.core.stats();
    assert_eq!((st.timeouts, st.marker_timeouts, st.resyncs), (2, 1, 2));
}

#[test]
fn a_marker_answered_by_another_scale_drops_the_link() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.after(0.3);
    w.events();
    let s2 = w.read(ReadMode::Stable);
    w.input(b"I4 A \"9999\"\r\n");
    let events = w.events();
    assert_eq!(events.len(), 2, "{events:?}");
    match &events[0] {
        ScaleEvent::Error { id, message } => {
            assert_eq!(*id, s2);
            assert!(message.contains("9999") && message.contains("1234"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    let ScaleEvent::Disconnected { cause: LinkCause::Refused { problem } } = &events[1] else { panic!("{events:?}") };
    assert!(problem.contains("another scale"), "{problem}");
    assert!(w.core.poll_close().unwrap().contains("another scale"));
    assert_eq!(w.core.link_state(), ScaleLink::Down);
    assert_ne!(s, s2);
}

#[test]
fn commands_while_not_connected_or_identifying_are_refused_at_once() {
    let mut w = Wire::new(fast());
    let s = w.read(ReadMode::Stable);
    assert_eq!(w.error(s), "scale not connected");
    w.core.connected(0.0);
    let t = w.tare();
    assert!(w.error(t).contains("identifying"));
    assert_eq!(w.take_sent(), "@\r\n");
}

#[test]
fn a_lost_connection_reports_disconnected_once_and_ends_the_pending_command() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    assert_eq!(w.core.pending_ids(), [s]);
    let pulled = LinkCause::Io { error: "cable pulled".into() };
    w.core.connection_lost(pulled.clone());
    w.core.connection_lost(LinkCause::Closed);
    assert_eq!(w.events(), [ScaleEvent::Disconnected { cause: pulled }]);
    assert!(w.core.pending_ids().is_empty());
    assert_eq!(w.core.poll_timeout(), None);
    assert!(w.core.last_problem().unwrap().contains("cable pulled"));
    // the next connection identifies again, and `@` clears the tare
    w.core.connected(w.now);
    w.drain();
    w.input(b"I4 A \"1234\"\r\n");
    w.input(b"I2 A \"XS205 220 g\"\r\n");
    assert!(matches!(w.events()[..], [ScaleEvent::Connected { .. }]));
    assert_eq!(w.core.tare_state(), TareState::NotTared);
    assert_eq!(w.core.stats().connections, 2);
}

#[test]
fn a_command_given_while_another_is_pending_waits_its_turn() {
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    let si = w.read(ReadMode::Immediate);
    assert_eq!(w.take_sent(), "S\r\n");
    assert_eq!(w.core.pending_ids(), [s, si]);
    w.after(0.1);
    w.input(b"S S 1.00 g\r\n");
    assert_eq!(w.take_sent(), "SI\r\n");
    assert_eq!(w.core.poll_timeout(), Some(w.now + 0.2), "its timeout starts when it is sent");
    w.input(b"S S 2.00 g\r\n");
    assert_eq!(w.events(), [reading(s, 1.0, true, ReadMode::Stable), reading(si, 2.0, true, ReadMode::Immediate)]);
}

#[test]
fn invalid_settings_are_refused_naming_the_field_and_its_range() {
    assert!(ScaleSettings::default().validate().is_ok());
    let d = ScaleSettings::default;
    let cases = [
        (ScaleSettings { stable_timeout_s: f64::NAN, ..d() }, "stable_timeout_s", "[0.001, 3600]"),
        (ScaleSettings { immediate_timeout_s: 0.0, ..d() }, "immediate_timeout_s", "[0.001, 3600]"),
        (ScaleSettings { tare_timeout_s: 3600.5, ..d() }, "tare_timeout_s", "[0.001, 3600]"),
        (ScaleSettings { identify_timeout_s: -1.0, ..d() }, "identify_timeout_s", "[0.001, 3600]"),
        (ScaleSettings { resync_timeout_s: f64::INFINITY, ..d() }, "resync_timeout_s", "[0.001, 3600]"),
        (ScaleSettings { reconnect_interval_s: 1e19, ..d() }, "reconnect_interval_s", "[0.01, 3600]"),
        (ScaleSettings { reconnect_interval_s: 0.005, ..d() }, "reconnect_interval_s", "[0.01, 3600]"),
        (ScaleSettings { poll_read_timeout_s: 0.0, ..d() }, "poll_read_timeout_s", "[0.001, 1]"),
        (ScaleSettings { poll_read_timeout_s: 1.5, ..d() }, "poll_read_timeout_s", "[0.001, 1]"),
    ];
    for (s, field, range) in cases {
        let e = s.validate().unwrap_err();
        assert_eq!(e.field, field);
        let text = e.to_string();
        assert!(text.contains(field) && text.contains(range), "{text}");
        assert!(ScaleCore::new(s).is_err());
    }
    // the bounds themselves are allowed
    let edges = ScaleSettings {
        stable_timeout_s: 0.001,
        immediate_timeout_s: 3600.0,
        tare_timeout_s: 0.001,
        identify_timeout_s: 3600.0,
        resync_timeout_s: 0.001,
        reconnect_interval_s: 3600.0,
        poll_read_timeout_s: 1.0,
    };
    assert_eq!(edges.validate(), Ok(()));
    let s: ScaleSettings = ron::from_str("(stable_timeout_s: 4.0)").unwrap();
    assert_eq!(s, ScaleSettings { stable_timeout_s: 4.0, ..ScaleSettings::default() });
    assert!(ron::from_str::<ScaleSettings>("(stable_timeout: 4.0)").is_err());
}

#[test]
fn the_worst_case_reply_time_is_resync_plus_the_command_timeout_plus_two_polls() {
    let d = ScaleSettings::default();
    assert!((d.worst_case_reply_s(ReadMode::Stable) - 13.04).abs() < 1e-9);
    assert!((d.worst_case_reply_s(ReadMode::Immediate) - 5.04).abs() < 1e-9);
    assert!((d.worst_case_tare_s() - 8.04).abs() < 1e-9);
    // and in virtual time the core itself stays within resync + timeout
    let mut w = Wire::tared(fast());
    let s = w.read(ReadMode::Stable);
    w.after(0.3);
    w.events();
    let start = w.now;
    let s2 = w.read(ReadMode::Stable);
    w.at(start + 0.2499);
    w.input(b"I4 A \"1234\"\r\n");
    w.at(start + 0.2499 + 0.3);
    assert_eq!(w.event(s2), ScaleEvent::Timeout { id: s2 });
    assert!(w.now - start <= fast().resync_timeout_s + fast().stable_timeout_s + 1e-9);
    assert!(w.now - start <= fast().worst_case_reply_s(ReadMode::Stable));
    assert_ne!(s, s2);
}

// ---------------------------------------------------------------- under random input

proptest! {
    #[test]
    fn line_reader_and_parser_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600), cuts in proptest::collection::vec(0usize..600, 0..8)) {
        let mut r = LineReader::new();
        let mut cuts = cuts;
        cuts.push(0);
        cuts.push(bytes.len());
        cuts.sort_unstable();
        for w in cuts.windows(2) {
            let (a, b) = (w[0].min(bytes.len()), w[1].min(bytes.len()));
            for line in r.push(&bytes[a..b]) {
                match line {
                    Ok(l) => {
                        prop_assert!(l.len() <= 128 && l.bytes().all(|b| (0x20..=0x7e).contains(&b)));
                        let _ = parse_reply(&l);
                    }
                    Err(e) => { let _ = e.to_string(); }
                }
            }
        }
    }

    #[test]
    fn parse_reply_never_panics_on_text(line in "\\PC{0,60}", words in proptest::collection::vec("(S|SI|T|Z|I2|I4|@|ES|A|D|I|B|\\+|-|Error|g|kg|mg|lb|\"|[0-9.+-]{1,6})", 0..6)) {
        let _ = parse_reply(&line);
        let _ = parse_reply(&words.join(" "));
    }

    #[test]
    fn a_padded_weight_in_g_kg_or_mg_parses_back_to_its_grams(centigrams in -10_000_000i64..10_000_000, pad in 1usize..12, unit in 0usize..3, stable in any::<bool>(), lead in 0usize..3) {
        let g = centigrams as f64 / 100.0;
        let value = match unit {
            0 => format!("{g:.2}"),
            1 => format!("{:.5}", centigrams as f64 / 100_000.0),
            _ => format!("{}", centigrams * 10),
        };
        let line = format!("{}S {}{}{value} {}", " ".repeat(lead), if stable { "S" } else { "D" }, " ".repeat(pad), ["g", "kg", "mg"][unit]);
        match parse_reply(&line) {
            Ok(Reply::Weight { stable: s, grams }) => {
                prop_assert_eq!(s, stable);
                prop_assert!((grams - g).abs() <= 1e-9 * g.abs().max(1.0), "{} -> {}", line, grams);
            }
            other => prop_assert!(false, "{} -> {:?}", line, other),
        }
    }

    /// Random bytes, commands and time steps: the core never panics, answers every command
    /// exactly once (or with `Disconnected`), and never later than resync + its timeout.
    #[test]
    fn the_core_answers_every_command_once_whatever_the_scale_sends(
        steps in proptest::collection::vec((0u8..4, proptest::collection::vec(any::<u8>(), 0..40), 0u32..400), 1..40),
    ) {
        let settings = fast();
        let mut w = Wire::up(settings);
        let words: [&[u8]; 8] = [b"I4 A \"1234\"\r\n", b"S S 1.00 g\r\n", b"T S 2.00 g\r\n", b"S D 3 g\r\n", b"ES\r\n", b"I4 A \"77\"\r\n", b"S S 1 lb\r\n", b"\r\n"];
        let mut asked: Vec<(RequestId, f64, f64)> = Vec::new();
        let mut answered: Vec<RequestId> = Vec::new();
        for (kind, bytes, dt_ms) in steps {
            w.after(f64::from(dt_ms) / 1000.0);
            match kind {
                0 => w.input(&bytes),
                1 => w.input(words[bytes.first().copied().unwrap_or(0) as usize % words.len()]),
                _ if w.core.pending_ids().is_empty() => {
                    let (id, bound) = if kind == 2 {
                        (w.tare(), settings.resync_timeout_s + settings.tare_timeout_s)
                    } else {
                        (w.read(ReadMode::Stable), settings.resync_timeout_s + settings.stable_timeout_s)
                    };
                    asked.push((id, w.now, bound));
                }
                _ => {}
            }
            for (t, e) in w.timed_events() {
                match e {
                    ScaleEvent::Disconnected { .. } | ScaleEvent::Connected { .. } => {}
                    ScaleEvent::Tared { id, .. } | ScaleEvent::Reading { id, .. } | ScaleEvent::OutOfRange { id, .. }
                    | ScaleEvent::Error { id, .. } | ScaleEvent::Timeout { id } => {
                        let Some(&(_, at, bound)) = asked.iter().find(|(a, _, _)| *a == id) else {
                            return Err(TestCaseError::fail(format!("an event for {id}, never asked")));
                        };
                        prop_assert!(t - at <= bound + 1e-9, "{} answered after {} s", id, t - at);
                        prop_assert!(!answered.contains(&id), "{} answered twice", id);
                        answered.push(id);
                    }
                }
            }
        }
        w.after(10.0);
        for (t, e) in w.timed_events() {
            if let ScaleEvent::Timeout { id } | ScaleEvent::Error { id, .. } = e {
                let Some(&(_, at, bound)) = asked.iter().find(|(a, _, _)| *a == id) else {
                    return Err(TestCaseError::fail(format!("an event for {id}, never asked")));
                };
                prop_assert!(t - at <= bound + 1e-9, "{} answered after {} s", id, t - at);
                answered.push(id);
            }
        }
        prop_assert_eq!(answered.len(), asked.len(), "every command answered, even when the link was dropped");
    }
}

// ---------------------------------------------------------------- the blocking driver

/// An in-memory link: every command line written makes its scripted reply readable at
/// once; a read with nothing pending returns `WouldBlock` (a port whose read timed out).
#[derive(Default)]
struct Memory {
    replies: VecDeque<(String, Vec<u8>)>,
    command: Vec<u8>,
    pending: VecDeque<u8>,
    written: String,
}

impl Memory {
    fn reply(mut self, to: &str, bytes: &[u8]) -> Self {
        self.replies.push_back((to.to_string(), bytes.to_vec()));
        self
    }
}

impl Read for Memory {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        if self.pending.is_empty() {
            return Err(io::ErrorKind::WouldBlock.into());
        }
        let n = self.pending.len().min(buf.len());
        for (dst, src) in buf.iter_mut().zip(self.pending.drain(..n)) {
            *dst = src;
        }
        Ok(n)
    }
}

impl Write for Memory {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        for &b in buf {
            self.written.push(char::from(b));
            if b == b'\n' {
                let cmd = String::from_utf8_lossy(&self.command).trim().to_string();
                self.command.clear();
                if self.replies.front().is_some_and(|(to, _)| *to == cmd)
                    && let Some((_, bytes)) = self.replies.pop_front()
                {
                    self.pending.extend(bytes);
                }
            } else {
                self.command.push(b);
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn the_blocking_driver_identifies_tares_reads_and_resyncs_after_a_timeout() {
    let link = Memory::default()
        .reply("@", b"I4 A \"1234\"\r\n")
        .reply("I2", b"I2 A \"XS205 220 g\"\r\n")
        .reply("T", b"T S 152.00 g\r\n")
        .reply("S", b"S S 10.50 g\r\n")
        .reply("SI", b"S D 3.25 g\r\n")
        .reply("Z", b"Z A\r\n")
        .reply("I4", b"S S 99.00 g\r\nI4 A \"1234\"\r\n")
        .reply("S", b"S S 0.00 g\r\n");
    let settings = ScaleSettings { immediate_timeout_s: 0.05, ..fast() };
    let mut d = ScaleDriver::new(link, settings);
    assert_eq!(d.read(ReadMode::Stable), Err(ScaleError::NotTared));
    assert_eq!(d.identify().unwrap(), "MT-SICS scale SN 1234 (XS205 220 g)");
    assert_eq!(d.tare(), Ok(152.0));
    assert_eq!(d.tare_state(), TareState::Tared);
    assert_eq!(d.read(ReadMode::Stable), Ok(Weight { grams: 10.5, stable: true }));
    assert_eq!(d.read(ReadMode::Immediate), Ok(Weight { grams: 3.25, stable: false }));
    d.zero().unwrap();
    let t = Instant::now();
    assert!(matches!(d.read(ReadMode::Immediate), Err(ScaleError::Timeout { .. })), "SI has no reply left");
    assert!(t.elapsed() < Duration::from_secs(2));
    assert_eq!(d.read(ReadMode::Stable), Ok(Weight { grams: 0.0, stable: true }), "after the marker");
    d.idle().unwrap();
    assert_eq!(d.link_mut().written, "@\r\nI2\r\nT\r\nS\r\nSI\r\nZ\r\nSI\r\nI4\r\nS\r\n");
    assert_eq!((d.discarded(), d.stats().timeouts), (1, 1));
}

#[test]
fn the_blocking_driver_with_bad_settings_sends_nothing_and_a_closed_link_is_disconnected() {
    let bad = ScaleSettings { poll_read_timeout_s: 0.0, ..ScaleSettings::default() };
    let mut d = ScaleDriver::new(Memory::default(), bad);
    assert!(matches!(d.tare(), Err(ScaleError::Settings(_))));
    assert_eq!(d.link_mut().written, "", "nothing sent with bad settings");

    struct Closed;
    impl Read for Closed {
        fn read(&mut self, _: &mut [u8]) -> io::Result<usize> {
            Ok(0)
        }
    }
    impl Write for Closed {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            Ok(buf.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }
    let mut d = ScaleDriver::new(Closed, fast());
    let e = d.tare().unwrap_err();
    assert_eq!(e, ScaleError::Disconnected);
    assert!(e.is_link_lost());
    assert_eq!(d.tare().unwrap_err(), ScaleError::NotConnected);
}

// ---------------------------------------------------------------- against the simulator

const WAIT: Duration = Duration::from_secs(5);

/// The simulator on 127.0.0.1:0 with `faults` (no defaults), ten times faster than real
/// time (settling 0.05 s).
fn sim(faults: &str, bench: &Bench) -> ScaleSimServer {
    let spec = FaultSpec::parse(faults, SCALE_FAULTS).unwrap();
    serve_scale_tcp(ScaleSim::new(bench.clone(), spec, 7, 10.0).unwrap(), "127.0.0.1:0").unwrap()
}

fn client_settings() -> ScaleSettings {
    ScaleSettings {
        stable_timeout_s: 2.0,
        immediate_timeout_s: 0.5,
        tare_timeout_s: 2.0,
        identify_timeout_s: 2.0,
        resync_timeout_s: 2.0,
        reconnect_interval_s: 0.1,
        poll_read_timeout_s: 0.02,
    }
}

fn client(server: &ScaleSimServer, settings: ScaleSettings) -> ScaleClient {
    let addr = server.addr().unwrap();
    ScaleClient::spawn(format!("tcp://{addr}").parse::<Endpoint>().unwrap(), settings)
}

fn next(c: &ScaleClient) -> ScaleEvent {
    c.recv_event_timeout(WAIT).unwrap_or_else(|| panic!("no scale event within {WAIT:?}: {}", c.describe()))
}

fn connected(c: &ScaleClient) -> String {
    match next(c) {
        ScaleEvent::Connected { device } => device,
        other => panic!("{other:?}"),
    }
}

fn tare(c: &ScaleClient, id: u64) -> f64 {
    c.send(&ScaleCommand::Tare { id: RequestId(id) });
    match next(c) {
        ScaleEvent::Tared { id: got, tare_g } if got == RequestId(id) => tare_g,
        other => panic!("{other:?}"),
    }
}

fn read(c: &ScaleClient, id: u64, mode: ReadMode) -> ScaleEvent {
    c.send(&ScaleCommand::Read { id: RequestId(id), mode });
    next(c)
}

fn reading_of(c: &ScaleClient, id: u64, mode: ReadMode) -> (f64, bool) {
    match read(c, id, mode) {
        ScaleEvent::Reading { id: got, grams, stable, mode: m } if got == RequestId(id) && m == mode => (grams, stable),
        other => panic!("{other:?}"),
    }
}

#[test]
fn client_connects_tares_and_reads_the_simulated_scale() {
    let bench = Bench::default();
    let server = sim("", &bench);
    let c = client(&server, client_settings());
    let device = connected(&c);
    assert_eq!(device, "MT-SICS scale SN 0123456789 (pourlab-sim 5100 g time-scale=10)");
    assert!(c.describe().contains("connected") && c.describe().contains("tcp://127.0.0.1:"), "{}", c.describe());
    bench.pour(30.0); // the tare empties the glass first
    assert_eq!(tare(&c, 1), 152.0);
    bench.pour(80.0);
    let (g, stable) = reading_of(&c, 2, ReadMode::Stable);
    assert!(stable && (70.0..=90.0).contains(&g), "{g}");
    let (g, _) = reading_of(&c, 3, ReadMode::Immediate);
    assert!((70.0..=90.0).contains(&g), "{g}");
    assert!(c.try_event().is_none());
}

#[test]
fn silence_is_a_timeout_and_the_next_read_works() {
    let bench = Bench::default();
    let server = sim("silence@2", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    tare(&c, 1);
    bench.pour(50.0);
    assert_eq!(read(&c, 2, ReadMode::Immediate), ScaleEvent::Timeout { id: RequestId(2) });
    let (g, _) = reading_of(&c, 3, ReadMode::Immediate);
    assert!((40.0..=60.0).contains(&g), "{g}");
}

#[test]
fn a_late_reply_is_discarded_and_the_next_read_is_right_however_soon_it_is_asked() {
    let bench = Bench::default();
    // late-s 10 at ten times speed: the reply comes after 1 s, the client waits 0.1 s
    let server = sim("late@2,late-s:10", &bench);
    let c = client(&server, ScaleSettings { immediate_timeout_s: 0.1, ..client_settings() });
    connected(&c);
    tare(&c, 1);
    let sent = Instant::now();
    assert_eq!(read(&c, 2, ReadMode::Immediate), ScaleEvent::Timeout { id: RequestId(2) });
    assert!(sent.elapsed() < Duration::from_secs(1), "timed out before the late reply");
    bench.pour(100.0);
    // asked at once: the marker waits for the late reply (about 0 g) and discards it
    let (g, _) = reading_of(&c, 3, ReadMode::Immediate);
    assert!((90.0..=110.0).contains(&g), "took the late reply: {g}");
    let state = c.describe();
    assert!(state.contains("1 timeouts, 1 stray lines discarded") && state.contains("1 resyncs"), "{state}");
    assert_eq!(server.fired().get("late"), Some(&1));
}

#[test]
fn a_disconnect_is_reported_then_the_client_reconnects_and_must_tare_again() {
    let bench = Bench::default();
    let server = sim("disconnect@2", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    tare(&c, 1);
    assert!(matches!(read(&c, 2, ReadMode::Stable), ScaleEvent::Disconnected { cause: LinkCause::Closed }));
    connected(&c);
    // reconnecting sends `@`, which clears the scale's tare
    match read(&c, 3, ReadMode::Stable) {
        ScaleEvent::Error { id, message } => {
            assert_eq!(id, RequestId(3));
            assert!(message.contains("not been tared"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    tare(&c, 4);
    bench.pour(20.0);
    let (g, _) = reading_of(&c, 5, ReadMode::Stable);
    assert!((10.0..=30.0).contains(&g), "{g}");
}

#[test]
fn garbled_split_and_cr_only_replies() {
    let bench = Bench::default();
    let server = sim("garble@2,split,cr-only,unsolicited,noise-g:0", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    assert_eq!(tare(&c, 1), 152.0);
    bench.pour(40.0);
    match read(&c, 2, ReadMode::Stable) {
        ScaleEvent::Error { id, message } => {
            assert_eq!(id, RequestId(2));
            assert!(message.contains("unreadable reply"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(reading_of(&c, 3, ReadMode::Stable), (40.0, true));
    let fired = server.fired();
    for fault in ["garble", "split", "cr-only", "unsolicited"] {
        assert!(fired.get(fault).is_some_and(|n| *n > 0), "{fault} never fired: {fired:?}");
    }
}

#[test]
fn replies_in_kg_and_lf_only_are_read() {
    let bench = Bench::default();
    let server = sim("kg,lf-only,noise-g:0", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    assert!((tare(&c, 1) - 152.0).abs() < 1e-9);
    bench.pour(123.4);
    let (g, _) = reading_of(&c, 2, ReadMode::Stable);
    assert!((g - 123.4).abs() < 1e-9, "{g}");
}

#[test]
fn device_errors_map_to_events() {
    let bench = Bench::default();
    let server = sim("unstable@2,overload@3,error@4,drift@1", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    tare(&c, 1);
    match read(&c, 2, ReadMode::Stable) {
        ScaleEvent::Error { message, .. } => assert!(message.contains("S I"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(read(&c, 3, ReadMode::Stable), ScaleEvent::OutOfRange { id: RequestId(3), overload: true });
    match read(&c, 4, ReadMode::Stable) {
        ScaleEvent::Error { message, .. } => assert!(message.contains("`ES`"), "{message}"),
        other => panic!("{other:?}"),
    }
    let (_, stable) = reading_of(&c, 5, ReadMode::Immediate);
    assert!(!stable, "drift: `S D`");
}

#[test]
fn a_power_cycle_loses_the_tare() {
    let bench = Bench::default();
    let server = sim("power-cycle@2", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    tare(&c, 1);
    match read(&c, 2, ReadMode::Stable) {
        ScaleEvent::Error { message, .. } => assert!(message.contains("restarted since the tare"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(tare(&c, 3), 152.0);
    bench.pour(60.0);
    let (g, _) = reading_of(&c, 4, ReadMode::Stable);
    assert!((50.0..=70.0).contains(&g), "{g}");
}

#[test]
fn commands_while_not_connected_are_refused() {
    // a port nobody listens on
    let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
    let endpoint: Endpoint = format!("tcp://127.0.0.1:{port}").parse().unwrap();
    let c = ScaleClient::spawn(endpoint, client_settings());
    match read(&c, 1, ReadMode::Stable) {
        ScaleEvent::Error { id, message } => assert_eq!((id, message.as_str()), (RequestId(1), "scale not connected")),
        other => panic!("{other:?}"),
    }
    assert!(c.describe().contains("not connected"), "{}", c.describe());
}

#[test]
fn a_client_with_invalid_settings_refuses_every_command_saying_why() {
    let settings = ScaleSettings { reconnect_interval_s: 1e19, ..client_settings() };
    let c = ScaleClient::spawn("tcp://127.0.0.1:1".parse().unwrap(), settings);
    match read(&c, 1, ReadMode::Stable) {
        ScaleEvent::Error { message, .. } => assert!(message.contains("reconnect_interval_s"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert!(c.describe().contains("not started"), "{}", c.describe());
}

#[test]
fn dropping_the_client_stops_a_command_in_flight_promptly() {
    let bench = Bench::default();
    let server = sim("silence", &bench);
    let c = client(&server, ScaleSettings { stable_timeout_s: 30.0, ..client_settings() });
    connected(&c);
    c.send(&ScaleCommand::Tare { id: RequestId(1) });
    std::thread::sleep(Duration::from_millis(100));
    let t = Instant::now();
    drop(c);
    assert!(t.elapsed() < Duration::from_secs(2), "drop took {:?}", t.elapsed());
}

#[test]
fn a_custom_opener_is_retried_until_it_connects() {
    let bench = Bench::default();
    let server = sim("", &bench);
    let addr = server.addr().unwrap();
    let mut attempts = 0;
    let opener = Box::new(move || -> io::Result<Box<dyn Link>> {
        attempts += 1;
        if attempts < 3 {
            return Err(io::Error::other(format!("attempt {attempts} refused")));
        }
        let s = std::net::TcpStream::connect(addr)?;
        s.set_read_timeout(Some(Duration::from_millis(20)))?;
        Ok(Box::new(s))
    });
    let c = ScaleClient::spawn_with(opener, "test opener".into(), client_settings());
    connected(&c);
    assert!(c.describe().starts_with("MT-SICS scale at test opener: connected"), "{}", c.describe());
}

/// A scripted scale link that panics when read after an `S` was written.
struct PanickingLink {
    command: Vec<u8>,
    pending: VecDeque<u8>,
    armed: bool,
}

impl Read for PanickingLink {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        assert!(!self.armed, "scripted panic inside the scale worker");
        if self.pending.is_empty() {
            std::thread::sleep(Duration::from_millis(5));
            return Err(io::ErrorKind::TimedOut.into());
        }
        let n = self.pending.len().min(buf.len());
        for (dst, src) in buf.iter_mut().zip(self.pending.drain(..n)) {
            *dst = src;
        }
        Ok(n)
    }
}

impl Write for PanickingLink {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        for &b in buf {
            if b != b'\n' {
                self.command.push(b);
                continue;
            }
            let reply: &[u8] = match String::from_utf8_lossy(&self.command).trim() {
                "@" | "I4" => b"I4 A \"P1\"\r\n",
                "I2" => b"I2 A \"panicky 1 g\"\r\n",
                "T" => b"T S 1.00 g\r\n",
                _ => {
                    self.armed = true;
                    b""
                }
            };
            self.pending.extend(reply);
            self.command.clear();
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

#[test]
fn a_panic_in_the_worker_becomes_an_error_and_disconnected_then_commands_are_refused() {
    let opener = Box::new(|| -> io::Result<Box<dyn Link>> {
        Ok(Box::new(PanickingLink { command: Vec::new(), pending: VecDeque::new(), armed: false }))
    });
    let c = ScaleClient::spawn_with(opener, "panicking link".into(), client_settings());
    assert_eq!(connected(&c), "MT-SICS scale SN P1 (panicky 1 g)");
    assert_eq!(tare(&c, 1), 1.0);
    match read(&c, 2, ReadMode::Stable) {
        ScaleEvent::Error { id, message } => {
            assert_eq!(id, RequestId(2));
            assert!(message.contains("panicked") && message.contains("scripted panic"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    match next(&c) {
        ScaleEvent::Disconnected { cause: LinkCause::DriverFailed { message } } => {
            assert!(message.contains("scripted panic"), "{message}")
        }
        other => panic!("{other:?}"),
    }
    match read(&c, 3, ReadMode::Stable) {
        ScaleEvent::Error { id, message } => {
            assert_eq!(id, RequestId(3));
            assert!(message.contains("panicked"), "{message}");
        }
        other => panic!("{other:?}"),
    }
    assert!(c.describe().contains("panicked"), "{}", c.describe());
}

/// A scale whose `I2` declares another time scale than the session's pace is refused once,
/// naming both numbers (`Connected`, then `Disconnected` with the typed cause); it is not
/// identified again and every later command fails with the same words. One at the
/// session's pace is taken, and a scale that declares nothing runs in real time.
#[test]
fn a_scale_at_another_time_scale_is_refused_once_naming_both() {
    for (model, expected, refused) in [
        (&b"I2 A \"pourlab-sim 5100 g time-scale=10\"\r\n"[..], 1.0, true),
        (b"I2 A \"XS205 220 g\"\r\n", 10.0, true),
        (b"I2 A \"pourlab-sim 5100 g time-scale=10\"\r\n", 10.0, false),
        (b"I2 A \"XS205 220 g\"\r\n", 1.0, false),
    ] {
        let mut w = Wire::new(client_settings());
        w.core.expect_time_scale(expected);
        w.core.connected(0.0);
        w.drain();
        w.input(b"I4 A \"1234\"\r\n");
        w.input(model);
        let events = w.events();
        let shown = String::from_utf8_lossy(model).trim().to_string();
        assert!(matches!(events.first(), Some(ScaleEvent::Connected { .. })), "{shown}: {events:?}");
        if !refused {
            assert_eq!(events.len(), 1, "{shown} at {expected}×: {events:?}");
            continue;
        }
        let Some(ScaleEvent::Disconnected { cause: LinkCause::Refused { problem } }) = events.get(1) else {
            panic!("{shown} at {expected}×: {events:?}")
        };
        assert!(problem.contains(&format!("this session at {expected}×")) && problem.contains("--speed"), "{problem}");
        assert!(w.core.poll_close().is_some(), "the link is closed");
        w.take_sent();
        // a new connection is not identified, and a command fails with the refusal
        w.core.connected(1.0);
        assert_eq!(w.take_sent(), "", "nothing is sent to a refused scale");
        assert!(w.core.poll_close().is_some());
        let id = w.tare();
        match w.event(id) {
            ScaleEvent::Error { message, .. } => assert!(message.contains("real time"), "{message}"),
            other => panic!("{other:?}"),
        }
    }
}
