//! The scale driver against a hostile MT-SICS scale: one that follows the protocol just well
//! enough. The scripted [`FakeScale`] is pure — given the command lines the core
//! transmitted, it decides the replies and *when* they arrive, in virtual time — and it
//! weighs a distinct weight per command: the n-th `S`/`SI` it answers reads n × 10 g (net,
//! 150 g more when its tare is gone), so a reading shifted onto another command is caught.
//!
//! Each test checks the events (ids, weights, timeouts within the worst case) and the wire
//! (what the core transmitted: the `I4` marker before a command after a timeout or a stray
//! line). The last test runs the threaded [`ScaleClient`] over loopback TCP against a
//! late-replying scale.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use pourlab::session::protocol::{ReadMode, RequestId, ScaleCommand, ScaleEvent};
use pourlab_hardware::link::Endpoint;
use pourlab_hardware::scale::{ScaleClient, ScaleCore, ScaleOutcome, ScaleSettings, TareState};

/// The driver's settings in these tests (s): the marker's timeout is longer than the
/// lateness of the late replies, so a resynchronisation succeeds.
fn settings() -> ScaleSettings {
    ScaleSettings {
        stable_timeout_s: 1.0,
        immediate_timeout_s: 0.5,
        tare_timeout_s: 0.8,
        identify_timeout_s: 0.5,
        resync_timeout_s: 1.0,
        reconnect_interval_s: 0.1,
        poll_read_timeout_s: 0.02,
    }
}

/// How long the fake takes to answer a command it answers at once (s).
const ANSWER_S: f64 = 0.005;
/// The fake's serial number.
const SERIAL: &str = "HOSTILE01";
/// The glass the fake's tare takes off (g).
const GLASS_G: f64 = 150.0;

type Lateness = Box<dyn FnMut(&str, u32) -> Option<f64>>;

/// A scripted MT-SICS scale. It answers in order (a reply never overtakes an earlier one),
/// the way a scale working through its input does.
struct FakeScale {
    settings: ScaleSettings,
    /// For the n-th (1-based) command of a kind (`S`, `SI`, `T`): how long after the
    /// driver's timeout for it the reply comes; `None`: at once.
    late: Lateness,
    /// The unit weighings are printed in: `g`, `kg`, `mg` or `lb`.
    unit: &'static str,
    /// Every reply to `S`, `SI` and `T` again this long after the first.
    duplicate_gap_s: Option<f64>,
    /// The replies to `@`, `I2` and `I4` too.
    duplicate_all: bool,
    /// Answers nothing any more.
    silent: bool,
    /// `S D` to every weighing.
    dynamic: bool,
    /// Garbage lines before every reply.
    garbage: bool,
    /// Restarts (banner, tare lost) just before answering weighing n.
    restart_before: Option<u32>,
    tared: bool,
    free_at: f64,
    counts: BTreeMap<String, u32>,
    weighings: u32,
    received: Vec<String>,
}

impl FakeScale {
    fn new() -> Self {
        FakeScale {
            settings: settings(),
            late: Box::new(|_, _| None),
            unit: "g",
            duplicate_gap_s: None,
            duplicate_all: false,
            silent: false,
            dynamic: false,
            garbage: false,
            restart_before: None,
            tared: false,
            free_at: 0.0,
            counts: BTreeMap::new(),
            weighings: 0,
            received: Vec::new(),
        }
    }

    fn late(mut self, late: impl FnMut(&str, u32) -> Option<f64> + 'static) -> Self {
        self.late = Box::new(late);
        self
    }

    fn timeout_s(&self, cmd: &str) -> f64 {
        match cmd {
            "S" => self.settings.stable_timeout_s,
            "SI" => self.settings.immediate_timeout_s,
            "T" => self.settings.tare_timeout_s,
            _ => self.settings.resync_timeout_s,
        }
    }

    fn weight_field(&self, grams: f64) -> String {
        match self.unit {
            "kg" => format!("{:>10.5} kg", grams / 1000.0),
            "mg" => format!("{:>10.0} mg", grams * 1000.0),
            "lb" => format!("{:>10.4} lb", grams / 453.592_37),
            _ => format!("{grams:>10.2} g"),
        }
    }

    /// The power-up banner now (after whatever is being sent): the tare is gone.
    fn restart(&mut self, now: f64) -> (f64, Vec<u8>) {
        self.tared = false;
        let at = now.max(self.free_at);
        self.free_at = at;
        (at, format!("I4 A \"{SERIAL}\"\r\n").into_bytes())
    }

    /// The replies to one command line received at `now`: (arrival time, bytes).
    fn respond(&mut self, line: &str, now: f64) -> Vec<(f64, Vec<u8>)> {
        self.received.push(line.to_string());
        if self.silent {
            return Vec::new();
        }
        let kind_n = {
            let n = self.counts.entry(line.to_string()).or_insert(0);
            *n += 1;
            *n
        };
        let at = (now + ANSWER_S).max(self.free_at);
        let mut out = Vec::new();
        let reply = match line {
            "@" => {
                self.tared = false;
                format!("I4 A \"{SERIAL}\"")
            }
            "I4" => format!("I4 A \"{SERIAL}\""),
            "I2" => "I2 A \"hostile 220 g\"".to_string(),
            "T" => {
                self.tared = true;
                format!("T S {GLASS_G:>10.2} g")
            }
            "S" | "SI" => {
                self.weighings += 1;
                let n = self.weighings;
                if self.restart_before == Some(n) {
                    out.push(self.restart(at));
                }
                let grams = f64::from(n) * 10.0 + if self.tared { 0.0 } else { GLASS_G };
                format!("S {} {}", if self.dynamic { "D" } else { "S" }, self.weight_field(grams))
            }
            _ => "ES".to_string(),
        };
        let lateness = (self.late)(line, kind_n);
        let t = at + lateness.map_or(0.0, |extra| self.timeout_s(line) + extra);
        if self.garbage {
            let mut junk = b"\xff\xfe\x00 junk\r\n#?!\r\n".to_vec();
            junk.extend(b"x".repeat(300));
            junk.extend(b"\r\n");
            out.push((t, junk));
        }
        let bytes = format!("{reply}\r\n").into_bytes();
        out.push((t, bytes.clone()));
        self.free_at = t;
        if let Some(gap) = self.duplicate_gap_s.filter(|_| self.duplicate_all || matches!(line, "S" | "SI" | "T")) {
            out.push((t + gap, bytes));
            self.free_at = t + gap;
        }
        out
    }
}

/// The core and the fake scale in virtual time (quinn's `Pair`): bytes the core transmits
/// reach the scale at once; the scale's replies arrive when it says.
struct Lab {
    core: ScaleCore,
    scale: FakeScale,
    now: f64,
    inbox: Vec<(f64, Vec<u8>)>,
    wire: Vec<String>,
    log: Vec<(f64, ScaleOutcome)>,
    next_id: u64,
}

impl Lab {
    /// Connected and identified (wire cleared).
    fn new(scale: FakeScale) -> Self {
        let mut lab = Lab {
            core: ScaleCore::new(settings()).unwrap(),
            scale,
            now: 0.0,
            inbox: Vec::new(),
            wire: Vec::new(),
            log: Vec::new(),
            next_id: 1,
        };
        lab.core.connected(0.0);
        lab.run_until(1.0);
        assert_eq!(
            lab.events(),
            [ScaleEvent::Connected { device: format!("MT-SICS scale SN {SERIAL} (hostile 220 g)") }]
        );
        assert_eq!(lab.take_wire(), ["@", "I2"]);
        lab
    }

    /// Connected and tared.
    fn tared(scale: FakeScale) -> Self {
        let mut lab = Self::new(scale);
        let (id, _, e) = lab.tare();
        assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
        assert_eq!(lab.take_wire(), ["T"]);
        lab
    }

    fn schedule(&mut self, at: f64, bytes: Vec<u8>) {
        let k = self.inbox.iter().position(|(t, _)| *t > at).unwrap_or(self.inbox.len());
        self.inbox.insert(k, (at, bytes));
    }

    /// Carries what the core transmits to the scale and what it reports to the log.
    fn pump(&mut self) {
        while let Some(bytes) = self.core.poll_transmit() {
            let text = String::from_utf8(bytes).expect("the core sends ASCII");
            let lines: Vec<String> = text.split("\r\n").filter(|l| !l.is_empty()).map(str::to_string).collect();
            assert_eq!(text, format!("{}\r\n", lines.join("\r\n")), "one command, CR LF");
            for line in lines {
                for (t, reply) in self.scale.respond(&line, self.now) {
                    self.schedule(t, reply);
                }
                self.wire.push(line);
            }
        }
        while let Some(o) = self.core.poll_outcome() {
            self.log.push((self.now, o));
        }
    }

    /// Advances to the next delivery or deadline, if it is due by `t_end`; false if none.
    fn step(&mut self, t_end: f64) -> bool {
        self.pump();
        let next_in = self.inbox.first().map(|(t, _)| *t);
        let next = match (next_in, self.core.poll_timeout()) {
            (Some(a), Some(b)) => a.min(b),
            (a, b) => match a.or(b) {
                Some(t) => t,
                None => return false,
            },
        };
        if next > t_end {
            return false;
        }
        self.now = self.now.max(next);
        while self.inbox.first().is_some_and(|(t, _)| *t <= self.now) {
            let (_, bytes) = self.inbox.remove(0);
            self.core.handle_input(&bytes, self.now);
            self.pump();
        }
        self.core.handle_timeout(self.now);
        self.pump();
        true
    }

    fn run_until(&mut self, t_end: f64) {
        while self.step(t_end) {}
        self.now = self.now.max(t_end);
        self.core.handle_timeout(self.now);
        self.pump();
    }

    fn events(&mut self) -> Vec<ScaleEvent> {
        std::mem::take(&mut self.log).into_iter().filter_map(|(_, o)| o.to_event()).collect()
    }

    fn take_wire(&mut self) -> Vec<String> {
        std::mem::take(&mut self.wire)
    }

    /// Gives `cmd` now and runs until its event: (id, seconds it took, the event).
    fn ask(&mut self, cmd: ScaleCommand) -> (RequestId, f64, ScaleEvent) {
        let id = match &cmd {
            ScaleCommand::Tare { id } | ScaleCommand::Read { id, .. } => *id,
        };
        let start = self.now;
        self.core.command(&cmd, self.now);
        self.pump();
        loop {
            if let Some(k) = self.log.iter().position(|(_, o)| match o {
                ScaleOutcome::Done { id: got, .. } => *got == id,
                ScaleOutcome::Disconnected(_) => true,
                _ => false,
            }) {
                let (t, o) = self.log.remove(k);
                let event = o.to_event().expect("an event");
                assert!(self.log.iter().all(|(_, o)| o.to_event().is_none()), "other events: {:?}", self.log);
                return (id, t - start, event);
            }
            assert!(self.step(start + 100.0), "no event for {id} within 100 s");
        }
    }

    fn id(&mut self) -> RequestId {
        self.next_id += 1;
        RequestId(self.next_id - 1)
    }

    fn tare(&mut self) -> (RequestId, f64, ScaleEvent) {
        let id = self.id();
        self.ask(ScaleCommand::Tare { id })
    }

    fn read(&mut self, mode: ReadMode) -> (RequestId, f64, ScaleEvent) {
        let id = self.id();
        self.ask(ScaleCommand::Read { id, mode })
    }

    /// Lets `dt` pass with nothing asked.
    fn pause(&mut self, dt: f64) {
        self.run_until(self.now + dt);
    }
}

/// The core's own bound: the marker's timeout plus the command's.
fn bound_s(mode: Option<ReadMode>) -> f64 {
    let s = settings();
    s.resync_timeout_s
        + match mode {
            Some(ReadMode::Stable) => s.stable_timeout_s,
            Some(ReadMode::Immediate) => s.immediate_timeout_s,
            None => s.tare_timeout_s,
        }
}

fn assert_within_worst_case(took_s: f64, mode: Option<ReadMode>) {
    assert!(took_s <= bound_s(mode) + 1e-9, "took {took_s} s, more than resync + timeout {}", bound_s(mode));
    let worst = match mode {
        Some(m) => settings().worst_case_reply_s(m),
        None => settings().worst_case_tare_s(),
    };
    assert!(took_s <= worst, "took {took_s} s, more than the published worst case {worst}");
}

fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

// ---------------------------------------------------------------- late

#[test]
fn late_past_the_timeout_on_every_reading_no_reading_is_ever_taken_for_another() {
    // the lab's scale: every `S` answered 0.3 s after the driver's timeout
    let late_s = |cmd: &str, _n: u32| (cmd == "S").then_some(0.3);
    for gap_s in [0.0, 2.0] {
        let mut lab = Lab::tared(FakeScale::new().late(late_s));
        for k in 0..6 {
            let (id, took, e) = lab.read(ReadMode::Stable);
            assert_eq!(e, ScaleEvent::Timeout { id }, "read {k}");
            assert_within_worst_case(took, Some(ReadMode::Stable));
            lab.pause(gap_s);
        }
        // every S after the first was preceded by the marker, and no reply was accepted
        let mut want = vec!["S"];
        for _ in 1..6 {
            want.extend(["I4", "S"]);
        }
        assert_eq!(lab.take_wire(), strs(&want), "gap {gap_s}");
        lab.pause(5.0);
        let st = lab.core.stats().clone();
        assert_eq!((st.timeouts, st.resyncs, st.marker_timeouts), (6, 5, 0), "{st:?}");
        assert_eq!(st.discarded, 6, "every late reply was discarded: {st:?}");
    }
}

#[test]
fn late_on_every_other_reading_each_accepted_reading_is_its_own_commands() {
    // odd-numbered weighings (S and SI alike) come 0.3 s after the driver's timeout
    let mut weighing = 0u32;
    let scale = FakeScale::new().late(move |cmd, _| {
        if cmd == "S" || cmd == "SI" {
            weighing += 1;
            (weighing % 2 == 1).then_some(0.3)
        } else {
            None
        }
    });
    let mut lab = Lab::tared(scale);
    let mut accepted = 0;
    for n in 1..=10u32 {
        let mode = if n % 3 == 0 { ReadMode::Immediate } else { ReadMode::Stable };
        let (id, took, e) = lab.read(mode);
        assert_within_worst_case(took, Some(mode));
        if n % 2 == 1 {
            assert_eq!(e, ScaleEvent::Timeout { id }, "weighing {n} was late");
        } else {
            // the n-th command the scale received answers with n × 10 g: its own
            assert_eq!(e, ScaleEvent::Reading { id, grams: f64::from(n) * 10.0, stable: true, mode }, "weighing {n}");
            accepted += 1;
        }
    }
    assert_eq!(accepted, 5);
    // one marker after each timeout, and only then
    let mut want = Vec::new();
    for n in 1..=10u32 {
        if n > 1 && (n - 1) % 2 == 1 {
            want.push("I4");
        }
        want.push(if n % 3 == 0 { "SI" } else { "S" });
    }
    assert_eq!(lab.take_wire(), strs(&want));
    assert_eq!(lab.scale.weighings, 10, "every read was sent, once");
}

#[test]
fn a_late_tare_is_a_timeout_and_reads_are_refused_until_the_next_tare() {
    let mut lab = Lab::new(FakeScale::new().late(|cmd, n| (cmd == "T" && n == 1).then_some(0.3)));
    let (id, took, e) = lab.tare();
    assert_eq!(e, ScaleEvent::Timeout { id });
    assert_within_worst_case(took, None);
    assert_eq!(lab.core.tare_state(), TareState::NotTared);
    let (id, took, e) = lab.read(ReadMode::Stable);
    match e {
        ScaleEvent::Error { id: got, message } => assert!(got == id && message.contains("not been tared"), "{message}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(took, 0.0, "refused at once");
    let (id, _, e) = lab.tare();
    assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
    let (id, _, e) = lab.read(ReadMode::Stable);
    assert_eq!(e, ScaleEvent::Reading { id, grams: 10.0, stable: true, mode: ReadMode::Stable });
    assert_eq!(lab.take_wire(), ["T", "I4", "T", "S"], "the refused read sent nothing");
}

// ---------------------------------------------------------------- duplicates

#[test]
fn duplicated_replies_are_discarded_and_the_next_command_resyncs() {
    for gap_s in [0.0, 0.05] {
        let mut scale = FakeScale::new();
        scale.duplicate_gap_s = Some(gap_s);
        let mut lab = Lab::new(scale);
        lab.pause(0.5);
        let (id, _, e) = lab.tare();
        assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
        for n in 1..=5u32 {
            lab.pause(0.5); // the session's settle time: the duplicate arrives meanwhile
            let (id, took, e) = lab.read(ReadMode::Stable);
            assert_eq!(e, ScaleEvent::Reading { id, grams: f64::from(n) * 10.0, stable: true, mode: ReadMode::Stable });
            assert!(took < 0.1, "{took}");
        }
        lab.pause(0.5);
        // the tare's and every reading's duplicate were discarded
        assert_eq!(lab.core.stats().discarded, 1 + 5, "gap {gap_s}: {:?}", lab.core.stats());
        let mut want = vec!["T"];
        for _ in 0..5 {
            want.extend(["I4", "S"]);
        }
        assert_eq!(lab.take_wire(), strs(&want), "gap {gap_s}");
        assert_eq!(lab.core.stats().restarts, 0);
    }
}

#[test]
fn a_scale_that_duplicates_even_the_marker_reply_gets_its_readings_refused_never_shifted() {
    // a duplicated `I4 A "<sn>"` is indistinguishable from a power-up banner: the core
    // takes the safe side (tare lost) and no weight is ever reported
    let mut scale = FakeScale::new();
    scale.duplicate_gap_s = Some(0.01);
    scale.duplicate_all = true;
    let mut lab = Lab::new(scale);
    let (id, _, e) = lab.tare();
    assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
    for _ in 0..3 {
        lab.pause(0.5);
        let (id, _, e) = lab.read(ReadMode::Stable);
        match e {
            ScaleEvent::Error { id: got, message } => assert!(got == id && message.contains("restarted"), "{message}"),
            other => panic!("{other:?}"),
        }
        let (id, _, e) = lab.tare();
        assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
    }
    assert!(lab.core.stats().restarts >= 3, "{:?}", lab.core.stats());
}

// ---------------------------------------------------------------- silence

#[test]
fn a_silent_scale_ends_every_command_in_timeout_within_the_worst_case() {
    let mut lab = Lab::tared(FakeScale::new());
    lab.scale.silent = true;
    let (id, took, e) = lab.read(ReadMode::Stable);
    assert_eq!(e, ScaleEvent::Timeout { id });
    assert!((took - settings().stable_timeout_s).abs() < 1e-9, "its own timeout: {took}");
    let asks: [Option<ReadMode>; 5] =
        [Some(ReadMode::Immediate), None, Some(ReadMode::Stable), None, Some(ReadMode::Stable)];
    for mode in asks {
        let (id, took, e) = match mode {
            Some(m) => lab.read(m),
            None => lab.tare(),
        };
        assert_eq!(e, ScaleEvent::Timeout { id });
        assert!((took - settings().resync_timeout_s).abs() < 1e-9, "the marker's timeout: {took}");
        assert_within_worst_case(took, mode);
    }
    assert_eq!(lab.take_wire(), ["S", "I4", "I4", "I4", "I4", "I4"], "nothing but markers after the timeout");
    assert_eq!(lab.core.tare_state(), TareState::Tared, "an unsent tare changes nothing");
    let st = lab.core.stats();
    assert_eq!((st.timeouts, st.marker_timeouts, st.resyncs), (6, 5, 5));
}

// ---------------------------------------------------------------- restarts

#[test]
fn a_power_up_banner_mid_session_loses_the_tare_and_reads_are_refused_until_the_next_tare() {
    let mut lab = Lab::tared(FakeScale::new());
    for n in 1..=2u32 {
        let (id, _, e) = lab.read(ReadMode::Stable);
        assert_eq!(e, ScaleEvent::Reading { id, grams: f64::from(n) * 10.0, stable: true, mode: ReadMode::Stable });
    }
    lab.pause(0.5);
    let (at, banner) = lab.scale.restart(lab.now);
    lab.schedule(at, banner);
    lab.pause(0.5);
    assert_eq!(lab.core.tare_state(), TareState::Lost);
    for mode in [ReadMode::Stable, ReadMode::Immediate] {
        let (id, took, e) = lab.read(mode);
        match e {
            ScaleEvent::Error { id: got, message } => {
                assert!(got == id && message.contains("restarted since the tare"), "{message}")
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(took, 0.0);
    }
    let (id, _, e) = lab.tare();
    assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
    let (id, _, e) = lab.read(ReadMode::Stable);
    assert_eq!(e, ScaleEvent::Reading { id, grams: 30.0, stable: true, mode: ReadMode::Stable });
    assert_eq!(
        lab.take_wire(),
        ["S", "S", "I4", "T", "S"],
        "refused reads sent nothing; the banner made the tare resync"
    );
    assert_eq!(lab.core.stats().restarts, 1);
}

#[test]
fn a_restart_just_before_a_reply_refuses_that_reading_which_includes_the_glass() {
    let mut scale = FakeScale::new();
    scale.restart_before = Some(2);
    let mut lab = Lab::tared(scale);
    let (id, _, e) = lab.read(ReadMode::Stable);
    assert_eq!(e, ScaleEvent::Reading { id, grams: 10.0, stable: true, mode: ReadMode::Stable });
    // the scale restarts, then answers 170 g (20 g + the glass): refused, never a reading
    let (id, _, e) = lab.read(ReadMode::Stable);
    match e {
        ScaleEvent::Error { id: got, message } => assert!(got == id && message.contains("restarted"), "{message}"),
        other => panic!("{other:?}"),
    }
    let (id, _, e) = lab.tare();
    assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
    let (id, _, e) = lab.read(ReadMode::Stable);
    assert_eq!(e, ScaleEvent::Reading { id, grams: 30.0, stable: true, mode: ReadMode::Stable });
    assert_eq!(lab.take_wire(), ["S", "S", "I4", "T", "S"]);
}

// ---------------------------------------------------------------- S D forever

#[test]
fn s_d_forever_a_stable_read_times_out_and_is_never_accepted() {
    let mut scale = FakeScale::new();
    scale.dynamic = true;
    let mut lab = Lab::tared(scale);
    for _ in 0..3 {
        let (id, took, e) = lab.read(ReadMode::Stable);
        assert_eq!(e, ScaleEvent::Timeout { id });
        assert_within_worst_case(took, Some(ReadMode::Stable));
    }
    // `SI` takes `S D` for what it is: its own weighing's value, not stable
    let (id, _, e) = lab.read(ReadMode::Immediate);
    assert_eq!(e, ScaleEvent::Reading { id, grams: 40.0, stable: false, mode: ReadMode::Immediate });
    assert_eq!(lab.take_wire(), ["S", "I4", "S", "I4", "S", "I4", "SI"]);
    assert_eq!(lab.core.stats().discarded, 3, "each `S D` to `S`");
}

// ---------------------------------------------------------------- units

#[test]
fn kg_and_mg_weighings_are_converted_to_grams() {
    for unit in ["kg", "mg"] {
        let mut scale = FakeScale::new();
        scale.unit = unit;
        let mut lab = Lab::tared(scale);
        for n in 1..=4u32 {
            let mode = if n % 2 == 0 { ReadMode::Immediate } else { ReadMode::Stable };
            let (id, _, e) = lab.read(mode);
            match e {
                ScaleEvent::Reading { id: got, grams, stable: true, mode: m } if got == id && m == mode => {
                    assert!((grams - f64::from(n) * 10.0).abs() < 1e-9, "{unit}: {grams}")
                }
                other => panic!("{unit}: {other:?}"),
            }
        }
        assert_eq!(lab.take_wire(), ["S", "SI", "S", "SI"]);
    }
}

#[test]
fn pounds_are_refused_as_an_error_and_cost_no_resync() {
    let mut scale = FakeScale::new();
    scale.unit = "lb";
    let mut lab = Lab::tared(scale);
    for mode in [ReadMode::Stable, ReadMode::Immediate, ReadMode::Stable] {
        let (id, _, e) = lab.read(mode);
        match e {
            ScaleEvent::Error { id: got, message } => {
                assert!(got == id && message.contains("`lb`") && message.contains("refused"), "{message}")
            }
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(lab.take_wire(), ["S", "SI", "S"], "the refusal answered its command");
    assert!(lab.core.in_sync());
}

// ---------------------------------------------------------------- garbage

#[test]
fn garbage_lines_are_discarded_counted_and_readings_stay_their_own() {
    let mut scale = FakeScale::new();
    scale.garbage = true;
    let mut lab = Lab::new(scale);
    let (id, _, e) = lab.tare();
    assert_eq!(e, ScaleEvent::Tared { id, tare_g: GLASS_G });
    for n in 1..=4u32 {
        // garbage while idle too
        let now = lab.now;
        lab.schedule(now + 0.1, b"\x80\x81 noise\r\nS S 999.00 g\r\nGARBAGE\r".to_vec());
        lab.pause(0.2);
        let (id, _, e) = lab.read(ReadMode::Stable);
        assert_eq!(e, ScaleEvent::Reading { id, grams: f64::from(n) * 10.0, stable: true, mode: ReadMode::Stable });
    }
    let st = lab.core.stats().clone();
    // 3 junk lines (1 non-ASCII, 1 overlong) before each of the 12 replies (`@`, `I2`, the
    // tare's marker, `T`, and 4 × marker and `S`), and 3 (1 non-ASCII) in each idle spell
    assert_eq!((st.unreadable, st.discarded), (2 * 12 + 4, 3 * 12 + 3 * 4), "{st:?}");
    let mut want = vec!["I4", "T"];
    for _ in 0..4 {
        want.extend(["I4", "S"]);
    }
    assert_eq!(lab.take_wire(), strs(&want));
}

// ---------------------------------------------------------------- the threaded client over TCP

/// A late scale on loopback TCP, answering one line at a time in order: every odd `S` comes
/// `late_s` after it was received. The n-th `S` reads n × 10 g.
fn serve_late_scale(late_s: f64, stop: Arc<AtomicBool>) -> (std::net::SocketAddr, std::thread::JoinHandle<()>) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = listener.local_addr().unwrap();
    let handle = std::thread::spawn(move || {
        let (stream, _) = listener.accept().unwrap();
        stream.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        let mut writer = stream.try_clone().unwrap();
        let mut reader = BufReader::new(stream);
        let mut weighings = 0u32;
        let mut line = String::new();
        while !stop.load(Ordering::Relaxed) {
            match reader.read_line(&mut line) {
                Ok(0) => return,
                Ok(_) if line.ends_with('\n') => {}
                Ok(_) => continue,
                Err(e) if matches!(e.kind(), std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut) => continue,
                Err(_) => return,
            }
            let cmd = std::mem::take(&mut line).trim().to_string();
            let reply = match cmd.as_str() {
                "@" | "I4" => format!("I4 A \"{SERIAL}\""),
                "I2" => "I2 A \"hostile 220 g\"".into(),
                "T" => format!("T S {GLASS_G:.2} g"),
                "S" => {
                    weighings += 1;
                    if weighings % 2 == 1 {
                        std::thread::sleep(Duration::from_secs_f64(late_s));
                    }
                    format!("S S {:.2} g", f64::from(weighings) * 10.0)
                }
                _ => "ES".into(),
            };
            if writer.write_all(format!("{reply}\r\n").as_bytes()).is_err() {
                return;
            }
        }
    });
    (addr, handle)
}

#[test]
fn the_threaded_client_over_tcp_with_a_late_scale_reads_only_its_own_weights() {
    let client_settings = ScaleSettings { stable_timeout_s: 0.6, resync_timeout_s: 2.0, ..settings() };
    let stop = Arc::new(AtomicBool::new(false));
    let (addr, server) = serve_late_scale(client_settings.stable_timeout_s + 0.3, Arc::clone(&stop));
    let c = ScaleClient::spawn(format!("tcp://{addr}").parse::<Endpoint>().unwrap(), client_settings);
    let wait = Duration::from_secs(10);
    let next = || c.recv_event_timeout(wait).unwrap_or_else(|| panic!("no event: {}", c.describe()));
    assert_eq!(next(), ScaleEvent::Connected { device: format!("MT-SICS scale SN {SERIAL} (hostile 220 g)") });
    c.send(&ScaleCommand::Tare { id: RequestId(1) });
    assert_eq!(next(), ScaleEvent::Tared { id: RequestId(1), tare_g: GLASS_G });
    for n in 1..=6u64 {
        let id = RequestId(10 + n);
        c.send(&ScaleCommand::Read { id, mode: ReadMode::Stable });
        let e = next();
        if n % 2 == 1 {
            assert_eq!(e, ScaleEvent::Timeout { id }, "S #{n} was late");
        } else {
            assert_eq!(e, ScaleEvent::Reading { id, grams: n as f64 * 10.0, stable: true, mode: ReadMode::Stable });
        }
    }
    let state = c.describe();
    assert!(state.contains("3 timeouts") && state.contains("3 resyncs"), "{state}");
    drop(c);
    stop.store(true, Ordering::Relaxed);
    server.join().unwrap();
}
