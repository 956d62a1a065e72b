//! The Mettler-Toledo MT-SICS subset pourlab speaks, as pure code: requests and their
//! bytes, line framing of what the scale sends, and reply parsing. No I/O here — the
//! driver ([`crate::scale`]) and the simulator ([`crate::sim_scale`]) do that.
//!
//! * [`Request`] — `@`, `I2`, `I4`, `S`, `SI`, `Z`, `T`, each sent as ASCII ending CR LF.
//! * [`LineReader`] — cuts a byte stream into lines ([`crate::framing`] with MT-SICS's
//!   [`FRAMING`]). A line ends at CR LF, bare LF or bare
//!   CR (a CR LF split across two reads is one ending); lines are capped at
//!   [`MAX_LINE_BYTES`]; a line with bytes that are not printable ASCII is reported as
//!   such, never dropped silently; empty lines are skipped.
//! * [`parse_reply`] — one line into a [`Reply`]. Fields are split on whitespace (the
//!   column widths differ between models). Weights are converted to grams from `g`, `kg`
//!   and `mg`; any other unit is refused, never guessed.
//!
//! Neither parser panics on any input. Multi-line replies (`B` status, as from `I0`) and
//! streaming (`SIR`) are not part of the subset: a `B` line is reported as malformed.

use std::fmt::Write as _;

use crate::framing::{Endings, FrameError, Framing, LineFramer};

/// Longest line accepted, without its ending (bytes).
pub const MAX_LINE_BYTES: usize = 128;

/// A command pourlab sends to the scale.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Request {
    /// `@`: reset; the scale replies with its serial number. It also cancels pending
    /// commands and clears the tare memory.
    Reset,
    /// `I2`: type and capacity.
    Identify,
    /// `I4`: the serial number, `I4 A "<sn>"`, with no side effect. The driver's
    /// resynchronisation marker: its reply cannot be mistaken for a weight or a tare.
    SerialNumber,
    /// `S`: a stable weight (may take seconds).
    Stable,
    /// `SI`: the weight now, stable or not.
    Immediate,
    /// `Z`: set the zero point; answered by `Z A` ([`Reply::Zeroed`]) or a busy/range reply.
    Zero,
    /// `T`: tare the load on the pan; answered by `T S <w> <unit>` ([`Reply::Tared`]).
    Tare,
}

impl Request {
    /// The bytes to send: the command and CR LF.
    pub fn encode(self) -> &'static [u8] {
        match self {
            Self::Reset => b"@\r\n",
            Self::Identify => b"I2\r\n",
            Self::SerialNumber => b"I4\r\n",
            Self::Stable => b"S\r\n",
            Self::Immediate => b"SI\r\n",
            Self::Zero => b"Z\r\n",
            Self::Tare => b"T\r\n",
        }
    }

    /// The command as written (`S`, `SI`, …).
    pub fn name(self) -> &'static str {
        match self {
            Self::Reset => "@",
            Self::Identify => "I2",
            Self::SerialNumber => "I4",
            Self::Stable => "S",
            Self::Immediate => "SI",
            Self::Zero => "Z",
            Self::Tare => "T",
        }
    }

    /// The first tokens a reply to this request starts with (`@` is answered with `I4`
    /// or, by some models, `@`; `S` and `SI` both with `S`). The error replies `ES`,
    /// `ET` and `EL` answer any request and are not listed.
    pub fn prefix(self) -> &'static [&'static str] {
        match self {
            Self::Reset => &["I4", "@"],
            Self::Identify => &["I2"],
            Self::SerialNumber => &["I4"],
            Self::Stable => &["S"],
            Self::Immediate => &["S", "SI"],
            Self::Zero => &["Z"],
            Self::Tare => &["T"],
        }
    }

    /// True when a line starting with `token` can be the reply to this request
    /// (its own prefix, or `ES`/`ET`/`EL`).
    pub fn accepts(self, token: &str) -> bool {
        is_error_token(token) || self.prefix().contains(&token)
    }
}

/// True for the error replies that answer whatever command is in flight.
pub fn is_error_token(token: &str) -> bool {
    matches!(token, "ES" | "ET" | "EL")
}

/// A line that could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    /// The line is longer than [`MAX_LINE_BYTES`]; the rest up to the next line ending is
    /// discarded.
    #[error("line longer than {limit} bytes (starts `{start}`); discarded up to its end")]
    TooLong {
        /// The cap, [`MAX_LINE_BYTES`] (bytes, without the line ending).
        limit: usize,
        /// Its first bytes, non-printable ones escaped (`\xff`).
        start: String,
    },
    /// The line holds bytes that are not printable ASCII.
    #[error("line `{line}` holds bytes that are not printable ASCII")]
    NotAscii {
        /// The line, non-printable bytes escaped (`\xff`).
        line: String,
    },
}

impl LineError {
    /// The (escaped) text of the line as far as it was kept.
    pub fn text(&self) -> &str {
        match self {
            Self::TooLong { start, .. } => start,
            Self::NotAscii { line } => line,
        }
    }
}

/// `bytes` as text: printable ASCII as is, everything else as `\xNN`.
pub fn escape(bytes: &[u8]) -> String {
    let mut s = String::with_capacity(bytes.len());
    for &b in bytes {
        if is_printable(b) {
            s.push(char::from(b));
        } else {
            let _ = write!(s, "\\x{b:02x}");
        }
    }
    s
}

fn is_printable(b: u8) -> bool {
    (0x20..=0x7e).contains(&b)
}

/// How the scale's lines are cut ([`crate::framing`]): CR LF, LF or CR ends one, at most
/// [`MAX_LINE_BYTES`], printable ASCII only, blank lines skipped.
pub const FRAMING: Framing =
    Framing { endings: Endings::CrLfOrEither, max_line_bytes: MAX_LINE_BYTES, skip_blank: true, allowed: is_printable };

/// Cuts the scale's byte stream into lines ([`FRAMING`]); keeps partial lines between reads.
#[derive(Debug, Clone)]
pub struct LineReader {
    framer: LineFramer,
}

impl Default for LineReader {
    fn default() -> Self {
        Self::new()
    }
}

impl LineReader {
    /// A reader with nothing buffered, cutting lines by [`FRAMING`].
    pub fn new() -> Self {
        Self { framer: LineFramer::new(FRAMING) }
    }

    /// Feeds `bytes`; returns the lines they complete, in order (errors for lines that
    /// could not be read).
    pub fn push(&mut self, bytes: &[u8]) -> Vec<Result<String, LineError>> {
        self.framer.push(bytes);
        std::iter::from_fn(|| self.framer.next_line())
            .map(|r| {
                r.map_err(|e| match e {
                    FrameError::TooLong { start } => {
                        LineError::TooLong { limit: MAX_LINE_BYTES, start: escape(&start) }
                    }
                    FrameError::Bad { line, .. } => LineError::NotAscii { line: escape(&line) },
                })
            })
            .collect()
    }

    /// True when part of a line is buffered (waiting for its ending).
    pub fn has_partial(&self) -> bool {
        self.framer.has_partial()
    }

    /// Forgets any partial line (after a reconnect).
    pub fn clear(&mut self) {
        self.framer.clear();
    }
}

/// A reply of the scale.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// `I4 A "<sn>"` or `@ A "<sn>"`: the serial number (reply to `@`, and the banner a
    /// scale sends when it powers up).
    Identity {
        /// The serial number: the text between the line's first and last double quote.
        serial: String,
    },
    /// `I2 A "<type> <capacity> g"`.
    Type {
        /// Type and capacity as sent, between the first and last double quote (not parsed).
        text: String,
    },
    /// `S S <w> <unit>` (stable) or `S D <w> <unit>` (dynamic, from `SI`).
    Weight {
        /// True for status `S` (stable), false for `D` (dynamic: the weight was still moving).
        stable: bool,
        /// The weight converted to grams.
        grams: f64,
    },
    /// `<cmd> I`: busy, or no stable value in time.
    Busy {
        /// The reply's command token (`S`, `Z`, `T`, …).
        command: String,
    },
    /// `<cmd> +`: over the weighing range.
    Overload {
        /// The reply's command token.
        command: String,
    },
    /// `<cmd> -`: under the weighing range.
    Underload {
        /// The reply's command token.
        command: String,
    },
    /// `Z A`: zero set.
    Zeroed,
    /// `T S <w> <unit>`: tared; the tare weight.
    Tared {
        /// The tare weight, converted to grams from `g`, `kg` or `mg`.
        grams: f64,
    },
    /// `ES`: the scale did not understand the command.
    SyntaxError,
    /// `ET`: the scale received garbled bytes (parity, framing).
    TransmissionError,
    /// `EL`: the command cannot be carried out now.
    LogicError,
    /// `<cmd> <status> Error <code>` (e.g. `S S Error 10b`): a hardware fault.
    HardwareError {
        /// The reply's command token.
        command: String,
        /// The error code as sent.
        code: String,
    },
}

/// A line that is not a reply pourlab can use. Every message quotes the line.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ReplyError {
    /// The weight's unit is not `g`, `kg` or `mg` (or is missing): refused, not guessed.
    #[error("reply `{line}`: {}", match unit {
        Some(u) => format!("unit `{u}` is not g, kg or mg; the weight is refused rather than converted"),
        None => "no unit after the weight; the weight is refused".to_string(),
    })]
    Unit {
        /// The whole reply line, without its ending.
        line: String,
        /// The unit as sent, if there was one.
        unit: Option<String>,
    },
    /// A number that does not parse, or is not finite.
    #[error("reply `{line}`: `{token}` is not a finite decimal number")]
    Number {
        /// The whole reply line, without its ending.
        line: String,
        /// The token as sent: not a plain decimal (sign, digits, a point), or infinite in grams.
        token: String,
    },
    /// Anything else that is not a known reply.
    #[error("reply `{line}`: {reason}")]
    Malformed {
        /// The whole reply line, without its ending.
        line: String,
        /// What is wrong, in words (`no status after the command`, `no quoted text`, …).
        reason: String,
    },
}

/// Parses one line (without its ending) into a [`Reply`].
pub fn parse_reply(line: &str) -> Result<Reply, ReplyError> {
    let malformed = |reason: &str| ReplyError::Malformed { line: line.to_string(), reason: reason.to_string() };
    let tokens: Vec<&str> = line.split_whitespace().collect();
    let Some((&cmd, rest)) = tokens.split_first() else {
        return Err(malformed("empty line"));
    };
    match cmd {
        "ES" | "ET" | "EL" => {
            if !rest.is_empty() {
                return Err(malformed("an error reply carries nothing after its code"));
            }
            return Ok(match cmd {
                "ES" => Reply::SyntaxError,
                "ET" => Reply::TransmissionError,
                _ => Reply::LogicError,
            });
        }
        "I4" | "@" | "I2" | "S" | "SI" | "Z" | "T" => {}
        _ => return Err(malformed(&format!("unknown reply command `{cmd}`"))),
    }
    let Some((&status, args)) = rest.split_first() else {
        return Err(malformed("no status after the command"));
    };
    let command = cmd.to_string();
    if args.first() == Some(&"Error") {
        return match args {
            [_, code] => Ok(Reply::HardwareError { command, code: (*code).to_string() }),
            _ => Err(malformed("`Error` must be followed by exactly one code")),
        };
    }
    let no_args =
        |reply: Reply| if args.is_empty() { Ok(reply) } else { Err(malformed("unexpected data after the status")) };
    match (cmd, status) {
        (_, "I") => no_args(Reply::Busy { command }),
        (_, "+") => no_args(Reply::Overload { command }),
        (_, "-") => no_args(Reply::Underload { command }),
        (_, "B") => Err(malformed("multi-line replies (`B`) are not supported")),
        ("I4" | "@", "A") => Ok(Reply::Identity { serial: quoted(line)? }),
        ("I2", "A") => Ok(Reply::Type { text: quoted(line)? }),
        ("S" | "SI", "S" | "D") => Ok(Reply::Weight { stable: status == "S", grams: weight(line, args)? }),
        ("Z", "A") => no_args(Reply::Zeroed),
        ("T", "S") => Ok(Reply::Tared { grams: weight(line, args)? }),
        _ => Err(malformed(&format!("unknown status `{status}` for `{cmd}`"))),
    }
}

/// The text between the first and the last double quote of `line`.
fn quoted(line: &str) -> Result<String, ReplyError> {
    match (line.find('"'), line.rfind('"')) {
        (Some(a), Some(b)) if b > a => Ok(line[a + 1..b].to_string()),
        _ => Err(ReplyError::Malformed { line: line.to_string(), reason: "no quoted text".into() }),
    }
}

/// `<value> <unit>` in grams.
fn weight(line: &str, args: &[&str]) -> Result<f64, ReplyError> {
    let (value, unit) = match args {
        [] => return Err(ReplyError::Malformed { line: line.to_string(), reason: "no weight".into() }),
        [v] => (*v, None),
        [v, u] => (*v, Some(*u)),
        _ => {
            return Err(ReplyError::Malformed {
                line: line.to_string(),
                reason: "more than a weight and a unit".into(),
            });
        }
    };
    let x = decimal(value).ok_or_else(|| ReplyError::Number { line: line.to_string(), token: value.to_string() })?;
    let grams = match unit {
        Some("g") => x,
        Some("kg") => x * 1000.0,
        Some("mg") => x / 1000.0,
        other => return Err(ReplyError::Unit { line: line.to_string(), unit: other.map(str::to_string) }),
    };
    if grams.is_finite() {
        Ok(grams)
    } else {
        Err(ReplyError::Number { line: line.to_string(), token: value.to_string() })
    }
}

/// A plain decimal: optional sign, digits, optional point and digits (at least one digit).
fn decimal(token: &str) -> Option<f64> {
    let digits = token.strip_prefix(['+', '-']).unwrap_or(token);
    let mut points = 0;
    let mut any_digit = false;
    for c in digits.chars() {
        match c {
            '0'..='9' => any_digit = true,
            '.' => points += 1,
            _ => return None,
        }
    }
    if !any_digit || points > 1 {
        return None;
    }
    token.parse::<f64>().ok().filter(|x| x.is_finite())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lines(r: &mut LineReader, bytes: &[u8]) -> Vec<Result<String, LineError>> {
        r.push(bytes)
    }

    #[test]
    fn frames_crlf_lf_cr_and_a_crlf_split_across_reads() {
        let mut r = LineReader::new();
        assert_eq!(
            lines(&mut r, b"S S 1 g\r\nS S 2 g\nS S 3 g\r"),
            vec![Ok("S S 1 g".into()), Ok("S S 2 g".into()), Ok("S S 3 g".into())]
        );
        assert_eq!(lines(&mut r, b"\nS S"), vec![]);
        assert!(r.has_partial());
        assert_eq!(lines(&mut r, b" 4 g\r"), vec![Ok("S S 4 g".into())]);
        assert_eq!(lines(&mut r, b"\n\n\r\n   \r\n"), vec![]);
    }

    #[test]
    fn overlong_and_non_ascii_lines_are_errors_and_the_next_line_is_read() {
        let mut r = LineReader::new();
        let mut long = vec![b'x'; 300];
        long.extend_from_slice(b"\r\nT S 1 g\r\n");
        let out = lines(&mut r, &long);
        assert!(matches!(&out[0], Err(LineError::TooLong { limit: 128, start }) if start.len() == 128), "{out:?}");
        assert_eq!(out[1], Ok("T S 1 g".into()));
        assert_eq!(out.len(), 2);
        let exactly = [vec![b'y'; 128], b"\n".to_vec()].concat();
        assert_eq!(lines(&mut r, &exactly), vec![Ok("y".repeat(128))]);
        let out = lines(&mut r, b"S S \xff1\x00 g\r\nZ A\r\n");
        assert_eq!(out, vec![Err(LineError::NotAscii { line: "S S \\xff1\\x00 g".into() }), Ok("Z A".into())]);
    }

    #[test]
    fn parses_the_replies_of_the_subset() {
        let cases: Vec<(&str, Reply)> = vec![
            ("I4 A \"0123456789\"", Reply::Identity { serial: "0123456789".into() }),
            ("@ A \"B123\"", Reply::Identity { serial: "B123".into() }),
            ("I2 A \"XS205 220.0 g\"", Reply::Type { text: "XS205 220.0 g".into() }),
            ("S S     123.45 g", Reply::Weight { stable: true, grams: 123.45 }),
            ("S D  -1.5 g", Reply::Weight { stable: false, grams: -1.5 }),
            ("S S 0.1234 kg", Reply::Weight { stable: true, grams: 123.4 }),
            ("S S 1500 mg", Reply::Weight { stable: true, grams: 1.5 }),
            ("S I", Reply::Busy { command: "S".into() }),
            ("Z I", Reply::Busy { command: "Z".into() }),
            ("S +", Reply::Overload { command: "S".into() }),
            ("T -", Reply::Underload { command: "T".into() }),
            ("Z A", Reply::Zeroed),
            ("T S 152.00 g", Reply::Tared { grams: 152.0 }),
            ("ES", Reply::SyntaxError),
            ("ET", Reply::TransmissionError),
            ("EL", Reply::LogicError),
            ("S S Error 10b", Reply::HardwareError { command: "S".into(), code: "10b".into() }),
        ];
        for (line, want) in cases {
            let got = parse_reply(line).unwrap_or_else(|e| panic!("{line}: {e}"));
            match (&got, &want) {
                (Reply::Weight { stable: s1, grams: g1 }, Reply::Weight { stable: s2, grams: g2 }) => {
                    assert!(s1 == s2 && (g1 - g2).abs() < 1e-9, "{line}: {got:?}")
                }
                (Reply::Tared { grams: g1 }, Reply::Tared { grams: g2 }) => {
                    assert!((g1 - g2).abs() < 1e-9, "{line}: {got:?}")
                }
                _ => assert_eq!(got, want, "{line}"),
            }
        }
    }

    #[test]
    fn refuses_other_units_and_bad_numbers_naming_the_line() {
        for (line, want) in [
            ("S S 1.0 lb", "unit `lb`"),
            ("S S 1.0 oz", "unit `oz`"),
            ("S S 1.0", "no unit"),
            ("S S 1e3 g", "`1e3`"),
            ("S S inf g", "`inf`"),
            ("S S NaN g", "`NaN`"),
            ("S S 1.2.3 g", "`1.2.3`"),
            ("S S", "no weight"),
            ("S X 1 g", "unknown status `X`"),
            ("Q A", "unknown reply command `Q`"),
            ("I4 A 123", "no quoted text"),
            ("I0 B 0 \"I0\"", "unknown reply command"),
            ("S B", "not supported"),
            ("ES 1", "nothing after"),
            ("S S Error", "exactly one code"),
        ] {
            let e = parse_reply(line).unwrap_err().to_string();
            assert!(e.contains(want) && e.contains(line), "{line}: `{e}` lacks `{want}`");
        }
    }

    #[test]
    fn requests_encode_with_crlf_and_know_their_reply_prefixes() {
        assert_eq!(Request::Stable.encode(), b"S\r\n");
        assert_eq!(Request::Reset.encode(), b"@\r\n");
        assert_eq!(Request::SerialNumber.encode(), b"I4\r\n");
        assert!(Request::SerialNumber.accepts("I4") && !Request::SerialNumber.accepts("@"));
        assert!(Request::Reset.accepts("I4") && Request::Reset.accepts("@"));
        assert!(Request::Immediate.accepts("S") && !Request::Tare.accepts("S"));
        assert!(Request::Zero.accepts("EL"));
    }
}
