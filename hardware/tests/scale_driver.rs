//! The MT-SICS driver against scripted byte streams, the parsers under random input, and
//! the threaded client against the scale simulator on loopback TCP.

use std::collections::VecDeque;
use std::io::{self, Read, Write};
use std::time::{Duration, Instant};

use pourlab::session::protocol::{ReadMode, RequestId, ScaleCommand, ScaleEvent};
use pourlab_hardware::bench::Bench;
use pourlab_hardware::faults::FaultSpec;
use pourlab_hardware::link::Endpoint;
use pourlab_hardware::mtsics::{LineReader, Reply, parse_reply};
use pourlab_hardware::scale::{ScaleClient, ScaleDriver, ScaleError, ScaleSettings, TareState, Weight};
use pourlab_hardware::sim_scale::{SCALE_FAULTS, ScaleSim, ScaleSimServer, serve_scale_tcp};
use proptest::prelude::*;

// ---------------------------------------------------------------- scripted link

/// What a scripted read gives.
#[derive(Debug, Clone)]
enum Chunk {
    Data(Vec<u8>),
    Eof,
    Fail(io::ErrorKind),
}

/// A link whose reads follow a script: each command line written releases the next
/// reply script, whose chunks become readable `ms` after the write. A read waits up to
/// [`POLL`] for a chunk, then returns `TimedOut`, as a serial port does.
const POLL: Duration = Duration::from_millis(20);

#[derive(Default)]
struct Mock {
    replies: VecDeque<Vec<(u64, Chunk)>>,
    due: VecDeque<(Instant, Chunk)>,
    written: Vec<u8>,
}

impl Mock {
    /// Adds the reply to the next command: chunks at (ms after the write, bytes).
    fn reply(mut self, chunks: &[(u64, &[u8])]) -> Self {
        self.replies.push_back(chunks.iter().map(|(ms, b)| (*ms, Chunk::Data(b.to_vec()))).collect());
        self
    }

    /// Adds a reply of one chunk, at once.
    fn line(self, bytes: &[u8]) -> Self {
        self.reply(&[(0, bytes)])
    }

    /// Adds a reply that is the end of the stream (or an error).
    fn then(mut self, chunk: Chunk) -> Self {
        self.replies.push_back(vec![(0, chunk)]);
        self
    }

    /// Makes `bytes` readable now (unsolicited).
    fn inject(&mut self, bytes: &[u8]) {
        self.schedule(Instant::now(), Chunk::Data(bytes.to_vec()));
    }

    fn schedule(&mut self, at: Instant, chunk: Chunk) {
        let k = self.due.iter().position(|(t, _)| *t > at).unwrap_or(self.due.len());
        self.due.insert(k, (at, chunk));
    }

    fn written(&self) -> String {
        String::from_utf8_lossy(&self.written).into_owned()
    }
}

impl Read for Mock {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        // like a port with a read timeout: wait up to POLL for the next chunk
        let now = Instant::now();
        match self.due.front() {
            Some((t, _)) if *t <= now + POLL => std::thread::sleep(t.saturating_duration_since(now)),
            _ => {
                std::thread::sleep(POLL);
                return Err(io::ErrorKind::TimedOut.into());
            }
        }
        let Some((t, chunk)) = self.due.pop_front() else { return Err(io::ErrorKind::TimedOut.into()) };
        match chunk {
            Chunk::Data(mut bytes) => {
                let n = bytes.len().min(buf.len());
                buf[..n].copy_from_slice(&bytes[..n]);
                if n < bytes.len() {
                    self.due.push_front((t, Chunk::Data(bytes.split_off(n))));
                }
                Ok(n)
            }
            Chunk::Eof => {
                self.due.push_front((t, Chunk::Eof));
                Ok(0)
            }
            Chunk::Fail(kind) => Err(io::Error::new(kind, "scripted failure")),
        }
    }
}

impl Write for Mock {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let now = Instant::now();
        for &b in buf {
            self.written.push(b);
            if b == b'\n'
                && let Some(reply) = self.replies.pop_front()
            {
                for (ms, chunk) in reply {
                    self.schedule(now + Duration::from_millis(ms), chunk);
                }
            }
        }
        Ok(buf.len())
    }

    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

fn fast() -> ScaleSettings {
    ScaleSettings {
        stable_timeout_s: 0.3,
        immediate_timeout_s: 0.3,
        tare_timeout_s: 0.3,
        identify_timeout_s: 0.3,
        reconnect_interval_s: 0.1,
        poll_read_timeout_s: 0.02,
    }
}

/// A driver whose first command is a tare answered `T S 150.00 g`, already done.
fn tared(mock: Mock) -> ScaleDriver<Mock> {
    tared_with(mock, fast())
}

fn tared_with(mock: Mock, settings: ScaleSettings) -> ScaleDriver<Mock> {
    let mut replies = mock.replies;
    replies.push_front(vec![(0, Chunk::Data(b"T S 150.00 g\r\n".to_vec()))]);
    let mut d = ScaleDriver::new(Mock { replies, ..Mock::default() }, settings);
    assert_eq!(d.tare(), Ok(150.0));
    d
}

fn grams(r: Result<Weight, ScaleError>) -> f64 {
    match r {
        Ok(w) => w.grams,
        Err(e) => panic!("expected a weight, got {e:?}"),
    }
}

// ---------------------------------------------------------------- driver

#[test]
fn sends_crlf_commands_and_maps_the_replies() {
    let mock = Mock::default()
        .line(b"I4 A \"1234\"\r\n")
        .line(b"I2 A \"XS205 220 g\"\r\n")
        .line(b"T S     152.00 g\r\n")
        .line(b"S S      10.50 g\r\n")
        .line(b"S D       3.25 g\r\n")
        .line(b"Z A\r\n")
        .line(b"S S       0.00 g\r\n");
    let mut d = ScaleDriver::new(mock, fast());
    assert_eq!(d.identify().unwrap(), "MT-SICS scale SN 1234 (XS205 220 g)");
    assert_eq!(d.tare().unwrap(), 152.0);
    assert_eq!(d.read(ReadMode::Stable).unwrap(), Weight { grams: 10.5, stable: true });
    assert_eq!(d.read(ReadMode::Immediate).unwrap(), Weight { grams: 3.25, stable: false });
    d.zero().unwrap();
    assert_eq!(d.read(ReadMode::Stable).unwrap(), Weight { grams: 0.0, stable: true });
    assert_eq!(d.link_mut().written(), "@\r\nI2\r\nT\r\nS\r\nSI\r\nZ\r\nS\r\n");
    assert_eq!(d.discarded(), 0);
}

#[test]
fn identify_accepts_the_at_reply_and_keeps_the_serial_when_i2_fails() {
    let mut d = ScaleDriver::new(Mock::default().line(b"@ A \"B0123\"\r\n").line(b"ES\r\n"), fast());
    assert_eq!(d.identify().unwrap(), "MT-SICS scale SN B0123");
    let mut d = ScaleDriver::new(Mock::default().line(b"I4 A \"B0123\"\r\n"), fast());
    assert_eq!(d.identify().unwrap(), "MT-SICS scale SN B0123", "I2 timed out: serial kept");
    let mut d = ScaleDriver::new(Mock::default().line(b"ES\r\n"), fast());
    assert!(matches!(d.identify(), Err(ScaleError::Device { .. })));
}

#[test]
fn a_reply_split_mid_line_across_reads_is_one_line() {
    let mock = Mock::default().reply(&[(0, b"S S   1"), (5, b"2.5"), (10, b"0 g\r"), (15, b"\n")]);
    let mut d = tared(mock);
    assert_eq!(grams(d.read(ReadMode::Stable)), 12.5);
    assert_eq!(d.discarded(), 0);
}

#[test]
fn cr_only_and_lf_only_endings_and_a_crlf_split_across_reads() {
    let mock = Mock::default()
        .line(b"S S 1.00 g\r")
        .line(b"S S 2.00 g\n")
        .reply(&[(0, b"S S 3.00 g\r"), (10, b"\n")])
        .line(b"S S 4.00 g\r\n");
    let mut d = tared(mock);
    for want in [1.0, 2.0, 3.0, 4.0] {
        assert_eq!(grams(d.read(ReadMode::Stable)), want);
    }
    // the LF that came after the CR was no empty line, and nothing else was discarded
    assert_eq!(d.discarded(), 0);
}

#[test]
fn garbage_lines_are_discarded_and_a_garbled_reply_is_malformed() {
    let mock = Mock::default()
        .line(b"\xff\xfe noise\r\n#!junk\r\nS S 7.00 g\r\n")
        .line(b"S S 1\xff2.00 g\r\n")
        .line(b"S S 8.00 g\r\n");
    let mut d = tared(mock);
    assert_eq!(grams(d.read(ReadMode::Stable)), 7.0);
    assert_eq!(d.discarded(), 2);
    match d.read(ReadMode::Stable) {
        Err(ScaleError::Malformed { line, reason }) => {
            assert_eq!(line, "S S 1\\xff2.00 g");
            assert!(reason.contains("ASCII"), "{reason}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(grams(d.read(ReadMode::Stable)), 8.0);
}

#[test]
fn an_overlong_line_is_refused_and_the_next_line_is_read() {
    let noise = [b"x".repeat(200), b"\r\nS S 5.00 g\r\n".to_vec()].concat();
    let long_reply = [b"S S ".to_vec(), b"1".repeat(200), b" g\r\n".to_vec()].concat();
    let mock = Mock::default().line(&noise).line(&long_reply).line(b"S S 6.00 g\r\n");
    let mut d = tared(mock);
    assert_eq!(grams(d.read(ReadMode::Stable)), 5.0, "an overlong unrelated line is skipped");
    assert_eq!(d.discarded(), 1);
    match d.read(ReadMode::Stable) {
        Err(ScaleError::Malformed { reason, .. }) => assert!(reason.contains("128"), "{reason}"),
        other => panic!("{other:?}"),
    }
    assert_eq!(grams(d.read(ReadMode::Stable)), 6.0);
}

#[test]
fn kg_and_mg_are_converted_and_other_units_refused() {
    let mock = Mock::default()
        .line(b"S S     0.1234 kg\r\n")
        .line(b"S S   2500 mg\r\n")
        .line(b"S S 1.00 lb\r\n")
        .line(b"S S 1.00\r\n")
        .line(b"T S 0.1500 kg\r\n");
    let mut d = tared(mock);
    assert!((grams(d.read(ReadMode::Stable)) - 123.4).abs() < 1e-9);
    assert!((grams(d.read(ReadMode::Stable)) - 2.5).abs() < 1e-12);
    for unit in ["`lb`", "no unit"] {
        match d.read(ReadMode::Stable) {
            Err(e @ ScaleError::Unit(_)) => assert!(e.to_string().contains(unit), "{e}"),
            other => panic!("{other:?}"),
        }
    }
    assert!((d.tare().unwrap() - 150.0).abs() < 1e-9);
}

#[test]
fn unsolicited_lines_are_discarded_and_counted() {
    let mock = Mock::default().line(b"K C 4\r\nS D 99.00 g\r\nT S 5.00 g\r\nS S 12.00 g\r\n");
    let mut d = tared(mock);
    assert_eq!(grams(d.read(ReadMode::Stable)), 12.0, "S never answers `S D`: a stray value");
    assert_eq!(d.discarded(), 3);
    assert_eq!(d.stats().last_discarded.as_deref(), Some("T S 5.00 g"));
}

#[test]
fn a_late_reply_is_discarded_and_not_taken_as_the_next_answer() {
    // the reply to the first S comes 1 s after it, ten times its timeout
    let mock = Mock::default().reply(&[(1000, b"S S 111.00 g\r\n")]).line(b"S S 222.00 g\r\n");
    let mut d = tared_with(mock, ScaleSettings { stable_timeout_s: 0.1, ..fast() });
    let t = Instant::now();
    match d.read(ReadMode::Stable) {
        Err(e @ ScaleError::Timeout { .. }) => {
            assert!(e.to_string().contains("`S`") && e.to_string().contains("0.1 s"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(1), "timed out before the late reply");
    std::thread::sleep(Duration::from_millis(1200).saturating_sub(t.elapsed())); // the late reply is in the link now
    assert_eq!(grams(d.read(ReadMode::Stable)), 222.0);
    assert_eq!(d.discarded(), 1);
    assert_eq!(d.stats().last_discarded.as_deref(), Some("S S 111.00 g"));
    assert_eq!(d.stats().timeouts, 1);
}

#[test]
fn a_late_reply_of_another_command_arriving_during_the_next_one_is_discarded() {
    // S times out; its late reply arrives while the tare waits for `T S`
    let mock = Mock::default()
        .line(b"T S 150.00 g\r\n")
        .reply(&[(500, b"S S 111.00 g\r\n")])
        .reply(&[(1000, b"T S 150.00 g\r\n")]);
    let mut d = ScaleDriver::new(mock, ScaleSettings { stable_timeout_s: 0.05, tare_timeout_s: 5.0, ..fast() });
    assert_eq!(d.tare(), Ok(150.0));
    assert!(matches!(d.read(ReadMode::Stable), Err(ScaleError::Timeout { .. })));
    assert_eq!(d.tare(), Ok(150.0));
    assert_eq!(d.discarded(), 1);
    assert_eq!(d.stats().last_discarded.as_deref(), Some("S S 111.00 g"));
}

#[test]
fn a_partial_line_left_before_a_command_is_discarded() {
    let mut d = tared(Mock::default().line(b"S S 5.00 g\r\n"));
    d.link_mut().inject(b"S S 12");
    let t = Instant::now();
    assert_eq!(grams(d.read(ReadMode::Stable)), 5.0);
    assert!(t.elapsed() >= Duration::from_secs_f64(pourlab_hardware::scale::DRAIN_LIMIT_S), "waited for its end");
    assert_eq!(d.discarded(), 1);
}

#[test]
fn a_duplicated_reply_is_discarded_before_the_next_command() {
    let mock = Mock::default()
        .line(b"S S 1.00 g\r\nS S 1.00 g\r\n")
        .reply(&[(0, b"S S 2.00 g\r\n"), (10, b"S S 2.00 g\r\n")])
        .line(b"S S 3.00 g\r\n");
    let mut d = tared(mock);
    assert_eq!(grams(d.read(ReadMode::Stable)), 1.0);
    assert_eq!(grams(d.read(ReadMode::Stable)), 2.0);
    assert_eq!(grams(d.read(ReadMode::Stable)), 3.0);
    assert_eq!(d.discarded(), 2);
}

#[test]
fn busy_out_of_range_and_device_errors() {
    let mock = Mock::default()
        .line(b"S I\r\n")
        .line(b"S +\r\n")
        .line(b"S -\r\n")
        .line(b"ES\r\n")
        .line(b"ET\r\n")
        .line(b"EL\r\n")
        .line(b"S S Error 10b\r\n")
        .line(b"T I\r\n")
        .line(b"Z +\r\n");
    let mut d = tared(mock);
    let e = d.read(ReadMode::Stable).unwrap_err();
    assert_eq!(e, ScaleError::Busy { command: "S".into() });
    assert!(e.to_string().contains("S I") && e.to_string().contains("no stable weight in time"), "{e}");
    assert_eq!(d.read(ReadMode::Stable).unwrap_err(), ScaleError::Overload { command: "S".into() });
    assert_eq!(d.read(ReadMode::Immediate).unwrap_err(), ScaleError::Underload { command: "S".into() });
    for want in ["syntax error", "transmission error", "logic error", "hardware error 10b"] {
        match d.read(ReadMode::Stable) {
            Err(e @ ScaleError::Device { .. }) => assert!(e.to_string().contains(want), "{e}"),
            other => panic!("{other:?}"),
        }
    }
    assert_eq!(d.tare().unwrap_err(), ScaleError::Busy { command: "T".into() });
    assert_eq!(d.tare_state(), TareState::Tared, "a refused tare keeps the old one");
    assert_eq!(d.zero().unwrap_err(), ScaleError::Overload { command: "Z".into() });
}

#[test]
fn end_of_stream_is_disconnected_and_link_errors_are_io() {
    let mut d = tared(Mock::default().then(Chunk::Eof));
    assert_eq!(d.read(ReadMode::Stable).unwrap_err(), ScaleError::Disconnected);
    assert!(ScaleError::Disconnected.is_link_lost());
    let mut d = tared(Mock::default().then(Chunk::Fail(io::ErrorKind::ConnectionReset)));
    match d.read(ReadMode::Stable) {
        Err(e @ ScaleError::Io(_)) => assert!(e.is_link_lost() && e.to_string().contains("scripted failure")),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_power_up_banner_loses_the_tare_until_the_next_tare() {
    let mock = Mock::default()
        .line(b"I4 A \"1234\"\r\nS S 160.00 g\r\n")
        .line(b"S S 160.00 g\r\n")
        .line(b"T S 152.00 g\r\n")
        .line(b"S S 8.00 g\r\n")
        .line(b"S S 9.00 g\r\n");
    let mut d = tared(mock);
    let e = d.read(ReadMode::Stable).unwrap_err();
    assert_eq!(e, ScaleError::TareLost);
    assert!(e.to_string().contains("restarted since the tare"), "{e}");
    assert_eq!(d.read(ReadMode::Stable).unwrap_err(), ScaleError::TareLost, "until the next tare");
    assert_eq!(d.tare(), Ok(152.0));
    assert_eq!(grams(d.read(ReadMode::Stable)), 8.0);
    // a banner that arrives while the driver is idle counts too
    d.link_mut().inject(b"I4 A \"1234\"\r\n");
    d.idle().unwrap();
    assert_eq!(d.tare_state(), TareState::Lost);
    assert_eq!(d.read(ReadMode::Stable).unwrap_err(), ScaleError::TareLost);
    assert_eq!(d.stats().restarts, 2);
}

#[test]
fn readings_before_any_tare_are_refused() {
    let mock = Mock::default().line(b"I4 A \"1\"\r\n").line(b"ES\r\n").line(b"S S 152.00 g\r\n");
    let mut d = ScaleDriver::new(mock, fast());
    d.identify().unwrap();
    assert_eq!(d.tare_state(), TareState::NotTared);
    let e = d.read(ReadMode::Stable).unwrap_err();
    assert_eq!(e, ScaleError::NotTared);
    assert!(e.to_string().contains("include the glass"), "{e}");
}

#[test]
fn invalid_settings_are_refused_naming_the_field() {
    let bad = ScaleSettings { stable_timeout_s: f64::NAN, ..ScaleSettings::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("stable_timeout_s"));
    let bad = ScaleSettings { poll_read_timeout_s: 0.0, ..ScaleSettings::default() };
    assert!(bad.validate().unwrap_err().to_string().contains("poll_read_timeout_s"));
    let mut d = ScaleDriver::new(Mock::default(), bad);
    assert!(matches!(d.tare(), Err(ScaleError::Settings(_))));
    assert_eq!(d.link_mut().written(), "", "nothing sent with bad settings");
    assert!(ScaleSettings::default().validate().is_ok());
    let s: ScaleSettings = ron::from_str("(stable_timeout_s: 4.0)").unwrap();
    assert_eq!(s, ScaleSettings { stable_timeout_s: 4.0, ..ScaleSettings::default() });
    assert!(ron::from_str::<ScaleSettings>("(stable_timeout: 4.0)").is_err());
}

// ---------------------------------------------------------------- parsers under random input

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

}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn the_driver_never_panics_on_random_replies(reply in proptest::collection::vec(any::<u8>(), 0..300)) {
        let settings = ScaleSettings { stable_timeout_s: 0.02, tare_timeout_s: 0.02, ..fast() };
        // ended, so that the drain does not wait for the rest of a partial line
        let reply = [reply, b"\r\n".to_vec()].concat();
        let mut d = ScaleDriver::new(Mock::default().line(&reply).line(&reply), settings);
        let _ = d.tare();
        let _ = d.read(ReadMode::Stable);
    }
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

fn reading(c: &ScaleClient, id: u64, mode: ReadMode) -> (f64, bool) {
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
    assert_eq!(device, "MT-SICS scale SN 0123456789 (pourlab-sim 5100 g)");
    assert!(c.describe().contains("connected") && c.describe().contains("tcp://127.0.0.1:"), "{}", c.describe());
    bench.pour(30.0); // the tare empties the glass first
    assert_eq!(tare(&c, 1), 152.0);
    bench.pour(80.0);
    let (g, stable) = reading(&c, 2, ReadMode::Stable);
    assert!(stable && (70.0..=90.0).contains(&g), "{g}");
    let (g, _) = reading(&c, 3, ReadMode::Immediate);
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
    let (g, _) = reading(&c, 3, ReadMode::Immediate);
    assert!((40.0..=60.0).contains(&g), "{g}");
}

#[test]
fn a_late_reply_is_discarded_and_the_next_read_is_right() {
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
    // the late reply (about 0 g, due 1 s after the request) arrives while the client is
    // idle and is discarded before the next command; wait 3 s so that a loaded machine
    // still delivers it first (MT-SICS has no ids: a reply later than the next command's
    // drain would be taken for it — the window this driver narrows, README)
    std::thread::sleep(Duration::from_millis(3000).saturating_sub(sent.elapsed()));
    let (g, _) = reading(&c, 3, ReadMode::Immediate);
    assert!((90.0..=110.0).contains(&g), "took the late reply: {g}");
    assert!(c.describe().contains("1 timeouts, 1 stray lines discarded"), "{}", c.describe());
    assert_eq!(server.fired().get("late"), Some(&1));
}

#[test]
fn a_disconnect_is_reported_then_the_client_reconnects_and_must_tare_again() {
    let bench = Bench::default();
    let server = sim("disconnect@2", &bench);
    let c = client(&server, client_settings());
    connected(&c);
    tare(&c, 1);
    assert_eq!(read(&c, 2, ReadMode::Stable), ScaleEvent::Disconnected);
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
    let (g, _) = reading(&c, 5, ReadMode::Stable);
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
    assert_eq!(reading(&c, 3, ReadMode::Stable), (40.0, true));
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
    let (g, _) = reading(&c, 2, ReadMode::Stable);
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
    let (_, stable) = reading(&c, 5, ReadMode::Immediate);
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
    let (g, _) = reading(&c, 4, ReadMode::Stable);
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
fn dropping_the_client_stops_a_command_in_flight_promptly() {
    let bench = Bench::default();
    let server = sim("silence", &bench);
    let c = client(&server, ScaleSettings { stable_timeout_s: 30.0, ..client_settings() });
    connected(&c);
    c.send(&ScaleCommand::Read { id: RequestId(1), mode: ReadMode::Stable });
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
    let opener = Box::new(move || -> io::Result<Box<dyn pourlab_hardware::link::Link>> {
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
