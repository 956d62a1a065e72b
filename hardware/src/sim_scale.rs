//! A simulated MT-SICS scale with fault injection, for pourlab's own driver and for any
//! third-party MT-SICS client: [`ScaleSim`] answers command lines (pure apart from the
//! shared [`Bench`] it weighs), and [`serve_scale_tcp`] / [`serve_scale_pty`] put it on a
//! loopback TCP port or a pseudo-terminal.
//!
//! Commands: `@` → `I4 A "<sn>"` (and, as on a real scale, the tare memory is cleared),
//! `I4` → the same without the reset, `I2` → `I2 A "pourlab-sim 5100 g"`, `S` → `S S <w> g`
//! after `settle-s`, `SI` → `S S <w> g` at once, `Z` → `Z A`, `T` → `T S <w> g` (the
//! simulated operator empties the glass first, see [`crate::bench`]); anything else →
//! `ES`. Weights are net (gross − zero − tare) with uniform noise of ±`noise-g`, printed
//! with two decimals in a padded column like a real scale's.
//!
//! Faults ([`SCALE_FAULTS`], grammar in [`crate::faults`]): each of `S`, `SI`, `T` and
//! `Z` is one opportunity of every fault that applies to it; `@`, `I2` and `I4` are always
//! answered faithfully, except for the line-ending modes `cr-only` and `lf-only`, which
//! count every command. A reconnect is not a power cycle: the tare survives it (`@` still
//! clears it, as it does on a real scale).
//!
//! What it does not simulate: streaming (`SIR`), multi-line replies, key presses, the
//! adjustment commands, baud rates.

use std::collections::BTreeMap;
use std::io::{self, Read, Write};
use std::net::{SocketAddr, TcpListener};
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crate::bench::Bench;
use crate::faults::{FaultPlan, FaultSpec, Known};
use crate::mtsics::LineReader;

/// The faults and settings of the scale simulator.
///
/// * `false-zero` — a weight reads `0.00 g` (S, SI);
/// * `unstable` — `S I` / `T I` / `Z I`: no stability in time (S, T, Z);
/// * `silence` — no reply at all;
/// * `late` — the reply comes after `late-s` seconds (later than a client's timeout);
/// * `split` — the reply is written in two parts with a pause between;
/// * `garble` — the reply carries a few non-ASCII bytes after its first token;
/// * `cr-only`, `lf-only` — lines end with a bare CR or a bare LF instead of CR LF;
/// * `unsolicited` — an extra line `S D <w> g` (a stray streamed value) before the reply;
/// * `disconnect` — the connection is closed instead of replying (TCP; on a pty, where
///   the scale side cannot hang up, it is silence, which is what a pulled cable shows);
/// * `power-cycle` — the scale restarts before the command: tare and zero are cleared and
///   the banner `I4 A "<sn>"` is sent, then the command is answered;
/// * `kg` — weights in kilograms (`S S     0.1234 kg`);
/// * `drift` — `SI` answers `S D` with a value 5–15 g off (still settling);
/// * `error` — `ES`, `ET`, `EL` in turn;
/// * `overload` — `S +` / `T +` / `Z +`;
/// * settings `noise-g` (±g on weights, default 10), `late-s` (default 3), `settle-s`
///   (how long `S`, `T` and `Z` take, default 0.5).
pub const SCALE_FAULTS: &[Known] = &[
    Known::Fault("false-zero"),
    Known::Fault("unstable"),
    Known::Fault("silence"),
    Known::Fault("late"),
    Known::Fault("split"),
    Known::Fault("garble"),
    Known::Fault("cr-only"),
    Known::Fault("lf-only"),
    Known::Fault("unsolicited"),
    Known::Fault("disconnect"),
    Known::Fault("power-cycle"),
    Known::Fault("kg"),
    Known::Fault("drift"),
    Known::Fault("error"),
    Known::Fault("overload"),
    Known::Setting("noise-g"),
    Known::Setting("late-s"),
    Known::Setting("settle-s"),
];

/// Default noise of a weight (g).
pub const DEFAULT_NOISE_G: f64 = 10.0;
/// Default delay of a `late` reply (s).
pub const DEFAULT_LATE_S: f64 = 3.0;
/// Default time `S`, `T` and `Z` take (s).
pub const DEFAULT_SETTLE_S: f64 = 0.5;
/// Pause inside a `split` reply (s, not scaled by the time scale: it is about framing).
pub const SPLIT_PAUSE_S: f64 = 0.04;

/// The default faults of the simulated scale, as the RAS paper's scale behaved: one
/// false zero in twenty readings and ±10 g: `false-zero=0.05,noise-g:10`.
pub fn scale_default_faults() -> FaultSpec {
    // a constant spec over the known names (a unit test parses it)
    FaultSpec::parse("false-zero=0.05,noise-g:10", SCALE_FAULTS).unwrap_or_default()
}

/// Something the server does with the link, in order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Output {
    /// Send these bytes as they are: a reply with its line ending, or half of a `split` one.
    Write(Vec<u8>),
    /// Wait this long before the next output.
    Pause(Duration),
    /// Close the connection (TCP); on a pty, stop answering this command.
    Disconnect,
}

/// A simulator that cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimScaleError {
    /// The time scale is not a finite number > 0.
    #[error("scale simulator time scale {0}: must be a finite number > 0 (1 = real time, 10 = ten times faster)")]
    TimeScale(f64),
    /// The fault spec names something the scale does not know.
    #[error("scale simulator faults: {0}")]
    Faults(#[from] crate::faults::FaultSpecError),
}

/// The simulated scale: answers one command line at a time.
#[derive(Debug, Clone)]
pub struct ScaleSim {
    bench: Bench,
    plan: FaultPlan,
    time_scale: f64,
    serial: String,
    model: String,
    zero_g: f64,
    tare_g: f64,
    errors: u64,
}

enum Ending {
    CrLf,
    Cr,
    Lf,
}

impl ScaleSim {
    /// A scale weighing `bench`, injecting `faults` (drawn from `seed`); `time_scale` > 1
    /// makes the simulated delays (`settle-s`, `late-s`) that many times shorter.
    pub fn new(bench: Bench, faults: FaultSpec, seed: u64, time_scale: f64) -> Result<Self, SimScaleError> {
        if !(time_scale.is_finite() && time_scale > 0.0) {
            return Err(SimScaleError::TimeScale(time_scale));
        }
        // a spec parsed against another device's names is refused here
        let faults = FaultSpec::parse(&faults.to_string(), SCALE_FAULTS)?;
        Ok(Self {
            bench,
            plan: FaultPlan::new(faults, seed),
            time_scale,
            serial: "0123456789".into(),
            // a simulator that runs faster than real time says so, as the bridge simulator
            // does in its WELCOME, so that the driver can refuse a session at another pace
            model: if time_scale == 1.0 {
                "pourlab-sim 5100 g".into()
            } else {
                format!("pourlab-sim 5100 g time-scale={time_scale}")
            },
            zero_g: 0.0,
            tare_g: 0.0,
            errors: 0,
        })
    }

    /// The same scale with another serial number.
    pub fn with_serial(mut self, serial: &str) -> Self {
        self.serial = serial.to_string();
        self
    }

    /// The serial number it reports.
    pub fn serial(&self) -> &str {
        &self.serial
    }

    /// The tare weight in use (g).
    pub fn tare_g(&self) -> f64 {
        self.tare_g
    }

    /// How often each fault fired.
    pub fn fired(&self) -> &BTreeMap<String, u64> {
        self.plan.fired()
    }

    fn net_g(&self) -> f64 {
        self.bench.state().gross_g() - self.zero_g - self.tare_g
    }

    fn noise_g(&mut self) -> f64 {
        let n = self.plan.setting("noise-g", DEFAULT_NOISE_G);
        (2.0 * self.plan.uniform("noise") - 1.0) * n
    }

    fn scaled(&self, s: f64) -> Duration {
        // settings are finite and ≥ 0 (the fault grammar checks): only an absurdly long
        // delay fails to convert, and it means "never"
        Duration::try_from_secs_f64(s / self.time_scale).unwrap_or(Duration::MAX)
    }

    /// The answer to one command line (without its ending): bytes to write, pauses, or a
    /// disconnect. Every command gets exactly one reply line, unless a fault says
    /// otherwise.
    pub fn respond(&mut self, line: &str) -> Vec<Output> {
        let ending = if self.plan.fires("cr-only") {
            Ending::Cr
        } else if self.plan.fires("lf-only") {
            Ending::Lf
        } else {
            Ending::CrLf
        };
        let cmd = line.trim();
        if !matches!(cmd, "S" | "SI" | "T" | "Z") {
            let reply = match cmd {
                "@" => {
                    // MT-SICS: the reset clears the tare memory (not the zero)
                    self.tare_g = 0.0;
                    format!("I4 A \"{}\"", self.serial)
                }
                "I4" => format!("I4 A \"{}\"", self.serial),
                "I2" => format!("I2 A \"{}\"", self.model),
                _ => "ES".into(),
            };
            return vec![Output::Write(with_ending(&reply, &ending))];
        }
        let is = |names: &[&str]| names.contains(&cmd);
        // every applicable fault gets its opportunity, whatever fires first
        let power_cycle = self.plan.fires("power-cycle");
        let disconnect = self.plan.fires("disconnect");
        let silence = self.plan.fires("silence");
        let late = self.plan.fires("late");
        let split = self.plan.fires("split");
        let garble = self.plan.fires("garble");
        let unsolicited = self.plan.fires("unsolicited");
        let error = self.plan.fires("error");
        let overload = self.plan.fires("overload");
        let unstable = is(&["S", "T", "Z"]) && self.plan.fires("unstable");
        let false_zero = is(&["S", "SI"]) && self.plan.fires("false-zero");
        let drift = is(&["SI"]) && self.plan.fires("drift");
        let kg = is(&["S", "SI", "T"]) && self.plan.fires("kg");

        let mut out = Vec::new();
        if power_cycle {
            self.tare_g = 0.0;
            self.zero_g = 0.0;
            out.push(Output::Write(with_ending(&format!("I4 A \"{}\"", self.serial), &ending)));
        }
        if disconnect {
            out.push(Output::Disconnect);
            return out;
        }
        if silence {
            return out;
        }
        let token = if cmd == "SI" { "S" } else { cmd };
        let mut settles = false;
        let reply = if error {
            self.errors += 1;
            ["ES", "ET", "EL"][((self.errors - 1) % 3) as usize].to_string()
        } else if overload {
            format!("{token} +")
        } else if unstable {
            settles = true;
            format!("{token} I")
        } else {
            match cmd {
                "S" | "SI" => {
                    settles = cmd == "S";
                    let noise = self.noise_g();
                    let mut w = if false_zero { 0.0 } else { self.net_g() + noise };
                    let status = if drift {
                        w += 5.0 + 10.0 * self.plan.uniform("drift");
                        "D"
                    } else {
                        "S"
                    };
                    format!("S {status} {}", weight_field(w, kg))
                }
                "T" => {
                    settles = true;
                    self.bench.empty_glass();
                    self.tare_g = self.bench.state().gross_g() - self.zero_g;
                    format!("T S {}", weight_field(self.tare_g, kg))
                }
                _ => {
                    settles = true;
                    self.zero_g = self.bench.state().gross_g();
                    self.tare_g = 0.0;
                    "Z A".to_string()
                }
            }
        };
        if unsolicited {
            let stray = self.net_g() + self.noise_g();
            out.push(Output::Write(with_ending(&format!("S D {}", weight_field(stray, false)), &ending)));
        }
        let delay_s = if late {
            self.plan.setting("late-s", DEFAULT_LATE_S)
        } else if settles {
            self.plan.setting("settle-s", DEFAULT_SETTLE_S)
        } else {
            0.0
        };
        if delay_s > 0.0 {
            out.push(Output::Pause(self.scaled(delay_s)));
        }
        let mut bytes = with_ending(&reply, &ending);
        if garble {
            let at = reply.find(' ').map_or(reply.len(), |k| k + 1);
            bytes.splice(at..at, [0xff, 0x07, b'#', 0x80]);
        }
        if split && bytes.len() > 1 {
            let tail = bytes.split_off(bytes.len() / 2);
            out.push(Output::Write(bytes));
            out.push(Output::Pause(Duration::from_secs_f64(SPLIT_PAUSE_S)));
            out.push(Output::Write(tail));
        } else {
            out.push(Output::Write(bytes));
        }
        out
    }
}

/// `     123.45 g` or `     0.1235 kg`.
fn weight_field(grams: f64, kg: bool) -> String {
    let (value, decimals, unit) = if kg { (grams / 1000.0, 4, "kg") } else { (grams, 2, "g") };
    let scale = 10f64.powi(decimals);
    let mut rounded = (value * scale).round() / scale;
    if rounded == 0.0 {
        rounded = 0.0; // no "-0.00"
    }
    format!("{rounded:>10.prec$} {unit}", prec = decimals as usize)
}

fn with_ending(line: &str, ending: &Ending) -> Vec<u8> {
    let mut b = line.as_bytes().to_vec();
    b.extend_from_slice(match ending {
        Ending::CrLf => b"\r\n",
        Ending::Cr => b"\r",
        Ending::Lf => b"\n",
    });
    b
}

/// A running simulator server; dropping it (or [`ScaleSimServer::stop`]) stops its
/// thread.
pub struct ScaleSimServer {
    stop: Arc<AtomicBool>,
    sim: Arc<Mutex<ScaleSim>>,
    worker: Option<JoinHandle<()>>,
    addr: Option<SocketAddr>,
    pty_path: Option<PathBuf>,
}

impl ScaleSimServer {
    /// The TCP address it listens on (TCP servers).
    pub fn addr(&self) -> Option<SocketAddr> {
        self.addr
    }

    /// The path of the pseudo-terminal a client opens (pty servers).
    pub fn pty_path(&self) -> Option<PathBuf> {
        self.pty_path.clone()
    }

    /// How often each fault fired so far.
    pub fn fired(&self) -> BTreeMap<String, u64> {
        lock(&self.sim).fired().clone()
    }

    /// The tare weight the simulated scale holds (g).
    pub fn tare_g(&self) -> f64 {
        lock(&self.sim).tare_g()
    }

    /// Stops the server and waits for its thread.
    pub fn stop(mut self) {
        self.shutdown();
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

impl Drop for ScaleSimServer {
    fn drop(&mut self) {
        self.shutdown();
    }
}

fn lock(sim: &Mutex<ScaleSim>) -> std::sync::MutexGuard<'_, ScaleSim> {
    match sim.lock() {
        Ok(g) => g,
        Err(p) => p.into_inner(),
    }
}

/// How long the server threads block in one read or accept (s).
const SERVER_POLL_S: f64 = 0.01;

/// Serves `sim` on TCP `addr` (e.g. `127.0.0.1:0`), one connection at a time; after a
/// disconnect it accepts the next, keeping the simulated scale's state.
pub fn serve_scale_tcp(sim: ScaleSim, addr: &str) -> io::Result<ScaleSimServer> {
    let listener =
        TcpListener::bind(addr).map_err(|e| io::Error::new(e.kind(), format!("scale simulator on {addr}: {e}")))?;
    let local = listener.local_addr()?;
    listener.set_nonblocking(true)?;
    let stop = Arc::new(AtomicBool::new(false));
    let sim = Arc::new(Mutex::new(sim));
    let (t_stop, t_sim) = (Arc::clone(&stop), Arc::clone(&sim));
    let worker = std::thread::Builder::new().name("pourlab-sim-scale-tcp".into()).spawn(move || {
        let poll = Duration::from_secs_f64(SERVER_POLL_S);
        while !t_stop.load(Ordering::Relaxed) {
            match listener.accept() {
                Ok((mut stream, _)) => {
                    let ready = stream
                        .set_nonblocking(false)
                        .and_then(|()| stream.set_read_timeout(Some(poll)))
                        .and_then(|()| stream.set_nodelay(true));
                    if ready.is_ok() {
                        serve_link(&mut stream, &t_sim, &t_stop, true);
                    }
                    let _ = stream.shutdown(std::net::Shutdown::Both);
                }
                // no client yet, or a transient accept error: keep listening
                Err(_) => std::thread::sleep(poll),
            }
        }
    })?;
    Ok(ScaleSimServer { stop, sim, worker: Some(worker), addr: Some(local), pty_path: None })
}

/// Serves `sim` on a new pseudo-terminal; a client opens [`ScaleSimServer::pty_path`] as
/// a serial port. The simulator keeps the terminal's own end open too, so the line stays
/// up between clients. `TTYPort::pair` is not thread-safe: create pty servers from one
/// thread at a time.
pub fn serve_scale_pty(sim: ScaleSim) -> io::Result<ScaleSimServer> {
    use serialport::SerialPort as _;
    let (mut master, slave) = serialport::TTYPort::pair().map_err(io::Error::from)?;
    let path = slave.name().map(PathBuf::from).ok_or_else(|| io::Error::other("the pty has no name"))?;
    master.set_timeout(Duration::from_secs_f64(SERVER_POLL_S)).map_err(io::Error::from)?;
    let stop = Arc::new(AtomicBool::new(false));
    let sim = Arc::new(Mutex::new(sim));
    let (t_stop, t_sim) = (Arc::clone(&stop), Arc::clone(&sim));
    let worker = std::thread::Builder::new().name("pourlab-sim-scale-pty".into()).spawn(move || {
        let _slave = slave; // held open for the life of the server
        while !t_stop.load(Ordering::Relaxed) {
            serve_link(&mut master, &t_sim, &t_stop, false);
            // an error on the master (no client yet, a hang-up): retry shortly
            std::thread::sleep(Duration::from_secs_f64(SERVER_POLL_S));
        }
    })?;
    Ok(ScaleSimServer { stop, sim, worker: Some(worker), addr: None, pty_path: Some(path) })
}

/// Answers commands on `link` until it closes, fails, disconnects (`can_close`) or the
/// server stops.
fn serve_link(link: &mut (impl Read + Write), sim: &Mutex<ScaleSim>, stop: &AtomicBool, can_close: bool) {
    let mut reader = LineReader::new();
    let mut buf = [0u8; 512];
    while !stop.load(Ordering::Relaxed) {
        let n = match link.read(&mut buf) {
            Ok(0) => return,
            Ok(n) => n,
            Err(e) if matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock) => continue,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => return,
        };
        for line in reader.push(&buf[..n]) {
            // a line the scale cannot read is a syntax error to it: `ES`
            let text = line.unwrap_or_else(|_| "\u{0}".into());
            let outputs = lock(sim).respond(&text);
            for output in outputs {
                match output {
                    Output::Write(bytes) => {
                        if link.write_all(&bytes).and_then(|()| link.flush()).is_err() {
                            return;
                        }
                    }
                    Output::Pause(d) => {
                        // None: a pause too long to represent lasts until the server stops
                        let until = Instant::now().checked_add(d);
                        while until.is_none_or(|u| Instant::now() < u) {
                            if stop.load(Ordering::Relaxed) {
                                return;
                            }
                            let left = until.map_or(Duration::MAX, |u| u.saturating_duration_since(Instant::now()));
                            std::thread::sleep(left.min(Duration::from_millis(10)));
                        }
                    }
                    Output::Disconnect if can_close => return,
                    Output::Disconnect => break,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mtsics::{Reply, parse_reply};

    fn sim(spec: &str) -> ScaleSim {
        ScaleSim::new(Bench::new(150.0), FaultSpec::parse(spec, SCALE_FAULTS).unwrap(), 1, 1000.0).unwrap()
    }

    fn text(out: &[Output]) -> String {
        out.iter()
            .filter_map(|o| match o {
                Output::Write(b) => Some(String::from_utf8_lossy(b).into_owned()),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn default_faults_parse() {
        assert_eq!(scale_default_faults().to_string(), "false-zero=0.05,noise-g:10");
    }

    #[test]
    fn answers_each_command_with_one_line() {
        let mut s = sim("noise-g:0");
        let bench = s.bench.clone();
        assert_eq!(text(&s.respond("@")), "I4 A \"0123456789\"\r\n");
        assert_eq!(text(&s.respond("I2")), "I2 A \"pourlab-sim 5100 g time-scale=1000\"\r\n", "it declares its pace");
        assert_eq!(text(&s.respond("T")), "T S     150.00 g\r\n");
        bench.pour(42.5);
        assert_eq!(text(&s.respond("S")), "S S      42.50 g\r\n");
        assert_eq!(text(&s.respond("SI")), "S S      42.50 g\r\n");
        assert_eq!(text(&s.respond("Z")), "Z A\r\n");
        assert_eq!(text(&s.respond("S")), "S S       0.00 g\r\n");
        assert_eq!(text(&s.respond("XYZ")), "ES\r\n");
        assert_eq!(text(&s.respond("@")), "I4 A \"0123456789\"\r\n");
    }

    #[test]
    fn faults_change_the_reply() {
        let mut s = sim("noise-g:0,kg@1,unstable@2,overload@3,error@4+5,drift@2,power-cycle@6,lf-only");
        s.bench.pour(123.4);
        assert_eq!(text(&s.respond("S")), "S S     0.2734 kg\n");
        assert_eq!(text(&s.respond("S")), "S I\n");
        assert_eq!(text(&s.respond("T")), "T +\n");
        assert_eq!(text(&s.respond("S")), "ES\n");
        assert_eq!(text(&s.respond("Z")), "ET\n");
        assert_eq!(text(&s.respond("SI")), "I4 A \"0123456789\"\nS S     273.40 g\n");
        let out = s.respond("SI");
        let Ok(Reply::Weight { stable: false, grams }) = parse_reply(text(&out).trim()) else { panic!("{out:?}") };
        assert!((278.4..=288.4).contains(&grams), "{grams}");
    }

    #[test]
    fn bad_time_scales_and_foreign_faults_are_refused() {
        assert!(ScaleSim::new(Bench::default(), FaultSpec::default(), 1, 0.0).is_err());
        assert!(ScaleSim::new(Bench::default(), FaultSpec::default(), 1, f64::NAN).is_err());
        let foreign = FaultSpec::parse("estop@1", &[Known::Fault("estop")]).unwrap();
        let e = ScaleSim::new(Bench::default(), foreign, 1, 1.0).unwrap_err().to_string();
        assert!(e.contains("estop"), "{e}");
    }
}
