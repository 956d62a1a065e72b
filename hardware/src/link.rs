//! Byte links to devices: a TCP stream or a serial port, named by an endpoint URL.
//!
//! * `tcp://HOST:PORT` — a TCP connection (MT-SICS scales with an Ethernet option listen
//!   on a model-specific port, 4001 and 8001 are common).
//! * `serial:///dev/ttyUSB0?baud=9600&parity=none&flow=none&data=8&stop=1` — a serial
//!   port; every query key is optional (9600 8N1, no flow control).
//!
//! [`open`] returns a [`Link`] whose `read` gives up after the read timeout with
//! `ErrorKind::TimedOut` (serial) or `WouldBlock`/`TimedOut` (TCP): the drivers poll on top
//! of it. This module only connects; it knows nothing of the protocols spoken on the link.

use std::fmt;
use std::io::{self, Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::str::FromStr;
use std::time::Duration;

use serde::{Deserialize, Serialize};

/// How long [`open`] waits for a TCP connection to be accepted (s).
pub const CONNECT_TIMEOUT_S: f64 = 1.0;

/// How long a write to a TCP link may block before it fails (s).
pub const WRITE_TIMEOUT_S: f64 = 2.0;

/// A byte link to a device: anything that reads, writes and can move to a worker thread.
pub trait Link: Read + Write + Send {}

impl<T: Read + Write + Send> Link for T {}

/// Parity of a serial port: the `parity=` key of a `serial://` endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Parity {
    /// No parity bit (`parity=none`, the default: the N of 8N1).
    #[default]
    None,
    /// An even parity bit (`parity=even`).
    Even,
    /// An odd parity bit (`parity=odd`).
    Odd,
}

/// Flow control of a serial port: the `flow=` key of a `serial://` endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Flow {
    /// No handshake (`flow=none`, the default).
    #[default]
    None,
    /// Software handshake with XON/XOFF characters (`flow=xonxoff`).
    XonXoff,
}

impl Parity {
    /// The word used in endpoint URLs.
    pub fn word(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Even => "even",
            Self::Odd => "odd",
        }
    }
}

impl Flow {
    /// The word used in endpoint URLs.
    pub fn word(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::XonXoff => "xonxoff",
        }
    }
}

/// Settings of a serial port. MT-SICS scales default to 9600 8N1; some models use
/// XON/XOFF.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SerialSettings {
    /// Baud rate in bits per second (`baud=`; default 9600, must be > 0).
    pub baud: u32,
    /// Parity bit (`parity=`; default none).
    pub parity: Parity,
    /// Flow control (`flow=`; default none).
    pub flow: Flow,
    /// Data bits per character: 7 or 8.
    pub data_bits: u8,
    /// Stop bits: 1 or 2.
    pub stop_bits: u8,
}

impl Default for SerialSettings {
    fn default() -> Self {
        Self { baud: 9600, parity: Parity::None, flow: Flow::None, data_bits: 8, stop_bits: 1 }
    }
}

impl SerialSettings {
    /// Checks the values a serial port accepts: baud > 0, 7 or 8 data bits, 1 or 2 stop
    /// bits. The message names the bad field.
    pub fn validate(&self) -> Result<(), EndpointError> {
        if self.baud == 0 {
            return Err(EndpointError("serial baud 0: the baud rate must be a positive number (e.g. 9600)".into()));
        }
        if !matches!(self.data_bits, 7 | 8) {
            return Err(EndpointError(format!("serial data bits {}: use 7 or 8", self.data_bits)));
        }
        if !matches!(self.stop_bits, 1 | 2) {
            return Err(EndpointError(format!("serial stop bits {}: use 1 or 2", self.stop_bits)));
        }
        Ok(())
    }
}

/// Where a device is: a TCP address or a serial port.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Endpoint {
    /// A TCP connection, from `tcp://HOST:PORT` (no path or query allowed).
    Tcp {
        /// `HOST:PORT` as written in the URL (port in 1..=65535); resolved only on connecting.
        addr: String,
    },
    /// A serial port, from `serial://PATH?KEY=VALUE&…` (keys baud, parity, flow, data, stop).
    Serial {
        /// Device path such as `/dev/ttyUSB0`: the URL after `serial://`, up to any `?`.
        path: String,
        /// Settings from the query; keys left out keep the defaults (9600 8N1, no flow control).
        settings: SerialSettings,
    },
}

/// An endpoint URL that could not be read, or serial settings a port does not accept.
/// The message names the bad part and what is accepted.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct EndpointError(pub String);

const USAGE: &str = "use tcp://HOST:PORT or serial:///dev/ttyX?baud=9600";

impl FromStr for Endpoint {
    type Err = EndpointError;

    fn from_str(url: &str) -> Result<Self, Self::Err> {
        let err = |what: String| EndpointError(format!("endpoint `{url}`: {what}"));
        let Some((scheme, rest)) = url.split_once("://") else {
            return Err(err(format!("no scheme — {USAGE}")));
        };
        match scheme {
            "tcp" => {
                if rest.contains(['/', '?']) {
                    return Err(err(format!("a tcp endpoint has no path or query — {USAGE}")));
                }
                let Some((host, port)) = rest.rsplit_once(':') else {
                    return Err(err(format!("no port in `{rest}` — {USAGE}")));
                };
                if host.is_empty() {
                    return Err(err(format!("no host before `:{port}` — {USAGE}")));
                }
                match port.parse::<u16>() {
                    Ok(p) if p > 0 => Ok(Self::Tcp { addr: rest.to_string() }),
                    _ => Err(err(format!("port `{port}` is not a number in 1..=65535"))),
                }
            }
            "serial" => {
                let (path, query) = match rest.split_once('?') {
                    Some((p, q)) => (p, Some(q)),
                    None => (rest, None),
                };
                if path.is_empty() {
                    return Err(err(format!("no device path — {USAGE}")));
                }
                let mut settings = SerialSettings::default();
                let mut seen: Vec<&str> = Vec::new();
                for pair in query.into_iter().flat_map(|q| q.split('&')) {
                    let Some((key, value)) = pair.split_once('=') else {
                        return Err(err(format!("query item `{pair}` is not KEY=VALUE")));
                    };
                    if seen.contains(&key) {
                        return Err(err(format!("`{key}` is given twice")));
                    }
                    seen.push(key);
                    match key {
                        "baud" => {
                            settings.baud =
                                value.parse().map_err(|_| err(format!("baud `{value}` is not a number")))?;
                        }
                        "parity" => {
                            settings.parity = match value {
                                "none" => Parity::None,
                                "even" => Parity::Even,
                                "odd" => Parity::Odd,
                                _ => return Err(err(format!("parity `{value}`: use none, even or odd"))),
                            }
                        }
                        "flow" => {
                            settings.flow = match value {
                                "none" => Flow::None,
                                "xonxoff" => Flow::XonXoff,
                                _ => return Err(err(format!("flow `{value}`: use none or xonxoff"))),
                            }
                        }
                        "data" => {
                            settings.data_bits = match value {
                                "7" => 7,
                                "8" => 8,
                                _ => return Err(err(format!("data `{value}`: use 7 or 8"))),
                            }
                        }
                        "stop" => {
                            settings.stop_bits = match value {
                                "1" => 1,
                                "2" => 2,
                                _ => return Err(err(format!("stop `{value}`: use 1 or 2"))),
                            }
                        }
                        _ => {
                            return Err(err(format!(
                                "unknown query key `{key}` (known: baud, parity, flow, data, stop)"
                            )));
                        }
                    }
                }
                settings.validate().map_err(|e| err(e.0))?;
                Ok(Self::Serial { path: path.to_string(), settings })
            }
            other => Err(EndpointError(format!("unknown scheme `{other}` in `{url}` — {USAGE}"))),
        }
    }
}

impl fmt::Display for Endpoint {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Tcp { addr } => write!(f, "tcp://{addr}"),
            Self::Serial { path, settings: s } => {
                write!(f, "serial://{path}?baud={}", s.baud)?;
                if s.parity != Parity::None {
                    write!(f, "&parity={}", s.parity.word())?;
                }
                if s.flow != Flow::None {
                    write!(f, "&flow={}", s.flow.word())?;
                }
                if s.data_bits != 8 {
                    write!(f, "&data={}", s.data_bits)?;
                }
                if s.stop_bits != 1 {
                    write!(f, "&stop={}", s.stop_bits)?;
                }
                Ok(())
            }
        }
    }
}

/// An I/O error with the endpoint and the step that failed in its message.
fn context(endpoint: &Endpoint, step: &str, e: impl fmt::Display, kind: io::ErrorKind) -> io::Error {
    io::Error::new(kind, format!("{endpoint}: {step}: {e}"))
}

/// Resolves `addr` and connects to the first of its addresses that answers within
/// `timeout` (each tried in turn); the error is the last address's, or `NotFound` when it
/// resolves to none. The one TCP connect of the drivers (scale links and the bridge
/// client).
pub fn connect_tcp(addr: &str, timeout: Duration) -> io::Result<TcpStream> {
    let mut last = io::Error::new(io::ErrorKind::NotFound, format!("`{addr}` resolves to no address"));
    for a in addr.to_socket_addrs()? {
        match TcpStream::connect_timeout(&a, timeout) {
            Ok(s) => return Ok(s),
            Err(e) => last = io::Error::new(e.kind(), format!("{a}: {e}")),
        }
    }
    Err(last)
}

/// Opens `endpoint`. Reads on the link return `TimedOut` or `WouldBlock` after
/// `read_timeout` without data. Errors name the endpoint.
pub fn open(endpoint: &Endpoint, read_timeout: Duration) -> io::Result<Box<dyn Link>> {
    if read_timeout.is_zero() {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{endpoint}: the read timeout must be positive (a zero timeout would block forever)"),
        ));
    }
    match endpoint {
        Endpoint::Tcp { addr } => {
            let stream = connect_tcp(addr, Duration::from_secs_f64(CONNECT_TIMEOUT_S))
                .map_err(|e| context(endpoint, "cannot connect", &e, e.kind()))?;
            let setup = |s: &TcpStream| -> io::Result<()> {
                s.set_read_timeout(Some(read_timeout))?;
                s.set_write_timeout(Some(Duration::from_secs_f64(WRITE_TIMEOUT_S)))?;
                s.set_nodelay(true)
            };
            setup(&stream).map_err(|e| context(endpoint, "cannot set up the connection", &e, e.kind()))?;
            Ok(Box::new(stream))
        }
        Endpoint::Serial { path, settings } => {
            settings.validate().map_err(|e| context(endpoint, "bad settings", e, io::ErrorKind::InvalidInput))?;
            let builder = serialport::new(path.as_str(), settings.baud)
                .parity(match settings.parity {
                    Parity::None => serialport::Parity::None,
                    Parity::Even => serialport::Parity::Even,
                    Parity::Odd => serialport::Parity::Odd,
                })
                .flow_control(match settings.flow {
                    Flow::None => serialport::FlowControl::None,
                    Flow::XonXoff => serialport::FlowControl::Software,
                })
                .data_bits(if settings.data_bits == 7 {
                    serialport::DataBits::Seven
                } else {
                    serialport::DataBits::Eight
                })
                .stop_bits(if settings.stop_bits == 2 { serialport::StopBits::Two } else { serialport::StopBits::One })
                .timeout(read_timeout);
            let port = builder.open_native().map_err(|e| {
                let kind = io::Error::from(e.clone()).kind();
                context(endpoint, "cannot open the serial port", e, kind)
            })?;
            Ok(Box::new(port))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<Endpoint, EndpointError> {
        s.parse()
    }

    #[test]
    fn parses_tcp_and_serial_with_defaults_and_round_trips() {
        assert_eq!(parse("tcp://127.0.0.1:4001").unwrap(), Endpoint::Tcp { addr: "127.0.0.1:4001".into() });
        let e = parse("serial:///dev/ttyUSB0").unwrap();
        assert_eq!(e, Endpoint::Serial { path: "/dev/ttyUSB0".into(), settings: SerialSettings::default() });
        let e = parse("serial:///dev/ttyS1?baud=19200&parity=even&flow=xonxoff&data=7&stop=2").unwrap();
        let Endpoint::Serial { settings, .. } = &e else { panic!("{e:?}") };
        assert_eq!(
            *settings,
            SerialSettings { baud: 19200, parity: Parity::Even, flow: Flow::XonXoff, data_bits: 7, stop_bits: 2 }
        );
        for url in ["tcp://scale.lab:8001", "serial:///dev/ttyS1?baud=19200&parity=even&flow=xonxoff&data=7&stop=2"] {
            assert_eq!(parse(url).unwrap().to_string(), url);
            assert_eq!(parse(&parse(url).unwrap().to_string()).unwrap(), parse(url).unwrap());
        }
    }

    #[test]
    fn errors_name_the_bad_part() {
        let cases = [
            ("udp://x", "unknown scheme `udp`"),
            ("udp://x", "tcp://HOST:PORT"),
            ("127.0.0.1:4001", "no scheme"),
            ("tcp://host", "no port"),
            ("tcp://:4001", "no host"),
            ("tcp://host:99999", "port `99999`"),
            ("tcp://host:x", "port `x`"),
            ("serial:///dev/ttyS0?baud=fast", "baud `fast` is not a number"),
            ("serial:///dev/ttyS0?baud=0", "baud 0"),
            ("serial:///dev/ttyS0?speed=9600", "unknown query key `speed`"),
            ("serial:///dev/ttyS0?parity=mark", "parity `mark`"),
            ("serial:///dev/ttyS0?flow=rtscts", "flow `rtscts`"),
            ("serial:///dev/ttyS0?data=9", "data `9`"),
            ("serial:///dev/ttyS0?stop=3", "stop `3`"),
            ("serial:///dev/ttyS0?baud=1&baud=2", "`baud` is given twice"),
            ("serial:///dev/ttyS0?baud", "not KEY=VALUE"),
            ("serial://?baud=9600", "no device path"),
        ];
        for (url, want) in cases {
            let e = parse(url).unwrap_err().to_string();
            assert!(e.contains(want), "{url}: `{e}` lacks `{want}`");
        }
    }

    #[test]
    fn serial_settings_deny_unknown_fields_and_default_missing_ones() {
        let s: SerialSettings = ron::from_str("(baud: 4800, flow: xonxoff)").unwrap();
        assert_eq!(s, SerialSettings { baud: 4800, flow: Flow::XonXoff, ..SerialSettings::default() });
        assert!(ron::from_str::<SerialSettings>("(bauds: 4800)").is_err());
    }

    #[test]
    fn open_names_the_endpoint_in_errors() {
        let e = parse("serial:///dev/pourlab-no-such-port").unwrap();
        let err = open(&e, Duration::from_millis(20)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains("serial:///dev/pourlab-no-such-port"), "{err}");
        // a port nobody listens on: bind one, learn its number, close it
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        let e = parse(&format!("tcp://127.0.0.1:{port}")).unwrap();
        let err = open(&e, Duration::from_millis(20)).err().map(|e| e.to_string()).unwrap_or_default();
        assert!(err.contains(&format!("tcp://127.0.0.1:{port}")), "{err}");
        assert!(open(&e, Duration::ZERO).is_err());
    }
}
