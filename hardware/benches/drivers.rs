//! The drivers' own overhead, without any device or wire: per reading, the MT-SICS scale
//! driver over an in-memory link (encode + write + frame + parse + validate); per upload,
//! the PA-10 bridge client's path for a 300-sample trajectory at 1/60 s (the second line
//! of defence, then every line encoded), and the parsers on their own.

use std::collections::VecDeque;
use std::hint::black_box;
use std::io::{self, Read, Write};
use std::time::Duration;

use criterion::measurement::WallTime;
use criterion::{BenchmarkGroup, Criterion, criterion_group, criterion_main};
use pourlab::session::protocol::{Motion, ReadMode, RequestId, RobotCommand, RobotEvent};
use pourlab::session::safety::{Pose, SafeTrajectory, SafetyLimits, check, min_jerk_move};
use pourlab_hardware::bridge::{ArmMode, BridgeMsg, encode_upload, parse_bridge, parse_client};
use pourlab_hardware::mtsics::{LineReader, parse_reply};
use pourlab_hardware::robot::{ClientCore, LinkState, RobotSettings};
use pourlab_hardware::scale::{ScaleDriver, ScaleSettings};

const READING: &[u8] = b"S S     123.45 g\r\n";
const TARED: &[u8] = b"T S      0.00 g\r\n";
const PROGRESS: &str = "PROGRESS 8 2.5 -0.34 0.0 1.15";

const DT_S: f64 = 1.0 / 60.0;
const SAMPLES: usize = 300;
/// The wrist position a tilt starts from (as in the client tests).
const START: Pose = Pose::new(-0.34, 0.0, 0.3);

fn group_settings<'a>(c: &'a mut Criterion, name: &str) -> BenchmarkGroup<'a, WallTime> {
    let mut g = c.benchmark_group(name);
    g.sample_size(30).warm_up_time(Duration::from_millis(500)).measurement_time(Duration::from_secs(2));
    g
}

// ---------------------------------------------------------------- scale

/// An in-memory link: every command line written makes its scripted reply readable; a
/// read with nothing pending returns `WouldBlock` at once (a port whose read timed out).
#[derive(Default)]
struct MockScale {
    command: Vec<u8>,
    pending: VecDeque<u8>,
}

impl Read for MockScale {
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

impl Write for MockScale {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        for &b in buf {
            if b == b'\n' {
                let reply: &[u8] = match self.command.as_slice() {
                    b"S\r" | b"SI\r" => READING,
                    b"T\r" => TARED,
                    _ => b"ES\r\n",
                };
                self.pending.extend(reply);
                self.command.clear();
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

fn scale(c: &mut Criterion) {
    let mut driver = ScaleDriver::new(MockScale::default(), ScaleSettings::default());
    driver.tare().expect("the mock tares");
    let w = driver.read(ReadMode::Stable).expect("the mock reads");
    assert!(w.stable && (w.grams - 123.45).abs() < 1e-9, "{w:?}");

    let mut g = group_settings(c, "scale");
    g.bench_function("driver_read_stable", |b| {
        b.iter(|| black_box(driver.read(black_box(ReadMode::Stable)).expect("reading")))
    });
    let line = std::str::from_utf8(&READING[..READING.len() - 2]).expect("ascii");
    g.bench_function("parse_reply", |b| b.iter(|| black_box(parse_reply(black_box(line)).expect("reply"))));
    let mut reader = LineReader::new();
    g.bench_function("line_reader_push", |b| {
        b.iter(|| {
            let lines = reader.push(black_box(READING));
            debug_assert_eq!(lines.len(), 1);
            black_box(lines)
        })
    });
    g.finish();
    assert_eq!(driver.discarded(), 0, "no reply was discarded");
}

// ---------------------------------------------------------------- robot

/// A 300-sample min-jerk tilt at 1/60 s from [`START`], gated by `check`.
fn tilt(limits: &SafetyLimits) -> SafeTrajectory {
    let to = Pose::new(START.y_m, START.z_m, 2.0);
    let min_s = (SAMPLES - 1) as f64 * DT_S;
    let t = check(min_jerk_move(START, to, DT_S, limits, 0.5, min_s), limits, START).expect("the tilt passes");
    assert_eq!(t.samples().len(), SAMPLES);
    t
}

fn drain(c: &mut ClientCore) -> Vec<String> {
    std::iter::from_fn(|| c.poll_transmit()).collect()
}

fn id_of(line: &str) -> RequestId {
    parse_client(line).expect("a client line").id().expect("an id")
}

/// A core through a scripted handshake with a `READY` bridge at [`START`].
fn ready_core(limits: SafetyLimits) -> ClientCore {
    let mut c = ClientCore::new(limits.clone(), RobotSettings::default()).expect("settings");
    c.connected(0.0);
    let hello = drain(&mut c);
    c.line_in(&format!("WELCOME {} 1 scripted bridge", id_of(&hello[0]).0), 0.01);
    let next = drain(&mut c);
    c.line_in(&BridgeMsg::Limits { id: id_of(&next[0]), limits }.to_string(), 0.02);
    c.line_in(&BridgeMsg::State { id: id_of(&next[1]), mode: ArmMode::Ready, pose: START }.to_string(), 0.03);
    let events: Vec<RobotEvent> = std::iter::from_fn(|| c.poll_event()).collect();
    assert_eq!(events, [RobotEvent::Connected { pose: START }, RobotEvent::Ready]);
    assert_eq!(c.link(), LinkState::Up);
    assert!(drain(&mut c).is_empty());
    c
}

fn robot(c: &mut Criterion) {
    let limits = SafetyLimits::default();
    let trajectory = tilt(&limits);
    let cmd = RobotCommand::Upload { id: RequestId(7), motion: Motion::Trial(0), trajectory: trajectory.clone() };
    let mut core = ready_core(limits.clone());
    core.command(&cmd, 1.0);
    assert_eq!(drain(&mut core).len(), SAMPLES + 2, "TRAJ, every PT, END");
    assert!(core.poll_event().is_none(), "the upload was not refused");
    let x_m = core.settings().x_m;

    let mut g = group_settings(c, "robot");
    g.bench_function("client_upload_300", |b| {
        b.iter(|| {
            core.command(black_box(&cmd), 1.0);
            let mut n = 0usize;
            while let Some(line) = core.poll_transmit() {
                n += line.len();
                black_box(line);
            }
            n
        })
    });
    assert!(trajectory.recheck(&limits, START).is_ok());
    g.bench_function("recheck_300", |b| b.iter(|| black_box(trajectory.recheck(black_box(&limits), black_box(START)))));
    g.bench_function("encode_upload_300", |b| {
        b.iter(|| black_box(encode_upload(RequestId(7), black_box(x_m), black_box(&trajectory), false)))
    });
    g.bench_function("parse_bridge_progress", |b| {
        b.iter(|| black_box(parse_bridge(black_box(PROGRESS)).expect("progress")))
    });
    g.finish();
    assert!(core.poll_event().is_none(), "no upload was refused");
}

criterion_group!(benches, scale, robot);
criterion_main!(benches);
