//! The RON session file: round trip, previous format version, bad files.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::file::{FORMAT_VERSION, FileError, SessionFile};
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{Event, OperatorEvent};
use pourlab::session::sim::{Harness, headless_operator};

fn finished_file() -> SessionFile {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    finished_file_with(cfg)
}

const V2_FIXTURE: &str = include_str!("fixtures/session-v2.ron");

/// A file of format version 2 (fault kinds as free text; written by pourlab before the
/// session contract) loads through the migration and replays to the learners it had then.
#[test]
fn version_2_file_loads_through_the_migration() {
    assert!(V2_FIXTURE.contains("format_version: 2"));
    assert!(V2_FIXTURE.contains("kind: \"robot fault\""));
    let file = SessionFile::from_ron(V2_FIXTURE).unwrap();
    assert_eq!(file.format_version, FORMAT_VERSION);
    let t = file.record.trials.iter().find(|t| !t.faults.is_empty()).unwrap();
    assert_eq!(t.faults[0].kind, pourlab::session::fault::FaultKind::RobotFault);
    let s = file.restore().unwrap();
    assert_eq!(s.trials().len(), 16);
    // the digest printed by the version-2 code that wrote the fixture
    assert_eq!(format!("{:016x}", s.digest()), "b868f71339f74a53");
    // an unknown fault kind is an error that names it
    let bad = V2_FIXTURE.replacen("kind: \"robot fault\"", "kind: \"gremlins\"", 1);
    let e = SessionFile::from_ron(&bad).unwrap_err().to_string();
    assert!(e.contains("gremlins") && e.contains("unknown fault kind"), "{e}");
}

/// A version-2 file of an aborted session said `Finished`; it is `Aborted` (resumable) now.
#[test]
fn version_2_aborted_session_becomes_resumable() {
    let text = V2_FIXTURE.replacen("status: Running", "status: Finished", 1);
    let mut f = SessionFile::from_ron(&text).unwrap();
    assert_eq!(f.status, pourlab::session::file::SessionStatus::Finished, "all epochs were done");
    f.record.trials.truncate(10);
    f.snapshots.truncate(1);
    f.format_version = 2;
    f.status = pourlab::session::file::SessionStatus::Finished;
    f.migrate().unwrap();
    assert_eq!(f.status, pourlab::session::file::SessionStatus::Aborted);
}

/// Version 1 had no tilt check: its sessions are today's with the check switched off.
fn v1_like_config() -> SessionConfig {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    cfg.tilt.min_mean_rad = 0.0;
    // nor a safety gate
    let wide = pourlab::task::Range::new(-1e9, 1e9);
    cfg.safety.y_m = wide;
    cfg.safety.z_m = wide;
    cfg.safety.phi_rad = wide;
    cfg.safety.max_speed = pourlab::session::safety::AxisLimits::new(1e9, 1e9, 1e9);
    cfg.safety.max_accel = pourlab::session::safety::AxisLimits::new(1e9, 1e9, 1e9);
    cfg
}

fn finished_file_with(cfg: SessionConfig) -> SessionFile {
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h.run(1_000_000);
    assert_eq!(h.session.state(), State::Finished);
    h.saves.last().unwrap().1.clone()
}

#[test]
fn save_load_save_is_byte_identical() {
    let file = finished_file();
    let a = file.to_ron().unwrap();
    let loaded = SessionFile::from_ron(&a).unwrap();
    assert_eq!(loaded, file);
    assert_eq!(loaded.to_ron().unwrap(), a);
    assert_eq!(loaded.restore().unwrap().digest(), file.restore().unwrap().digest());
}

const V1_FIXTURE: &str = include_str!("fixtures/session-v1.ron");

/// A file of format version 1 (no learner snapshots, no tilt attempts) still loads: the
/// migration rebuilds the snapshots by replaying the trials.
#[test]
fn previous_format_version_loads_and_migrates() {
    assert!(V1_FIXTURE.contains("format_version: 1"));
    assert!(!V1_FIXTURE.contains("snapshots"));
    let file = SessionFile::from_ron(V1_FIXTURE).unwrap();
    assert_eq!(file.format_version, FORMAT_VERSION);
    assert_eq!(file.snapshots.len(), 2, "one snapshot per epoch, rebuilt");
    let session = file.restore().unwrap();
    assert_eq!(session.trials().len(), 16);
    assert_eq!(
        session.digest(),
        finished_file_with(v1_like_config()).restore().unwrap().digest(),
        "same session as today's format"
    );
}

/// Regenerates the v1 fixture from today's format (run with `--ignored` after a change
/// that is meant to keep v1 compatible; the fixture is then committed).
#[test]
#[ignore]
fn write_v1_fixture() {
    let file = finished_file_with(v1_like_config());
    let mut text = file.to_ron().unwrap().replace(&format!("format_version: {FORMAT_VERSION}"), "format_version: 1");
    // v1 had neither snapshots nor tilt attempts
    let start = text.find("snapshots:").unwrap();
    let end = text[start..].find("\n)").map(|e| start + e).unwrap();
    text.replace_range(start..end, "");
    let mut out = String::new();
    let mut skipping = 0usize;
    for line in text.lines() {
        if line.trim_start().starts_with("tilt_attempts:") {
            skipping = if line.trim_end().ends_with("[],") || line.trim_end().ends_with("),],") { 0 } else { 1 };
            if line.contains(']') {
                skipping = 0;
            }
            continue;
        }
        if skipping > 0 {
            if line.trim_start().starts_with("],") {
                skipping = 0;
            }
            continue;
        }
        out.push_str(line);
        out.push('\n');
    }
    std::fs::write(concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/session-v1.ron"), out).unwrap();
}

#[test]
fn truncated_and_corrupt_files_name_line_and_column() {
    let text = finished_file().to_ron().unwrap();
    let truncated = &text[..text.len() / 2];
    match SessionFile::from_ron(truncated) {
        Err(FileError::Parse { line, column, message }) => {
            assert!(line > 1 && column >= 1, "{line}:{column} {message}");
        }
        other => panic!("truncated file gave {other:?}"),
    }
    let corrupt = text.replacen("fill_g: 190.0", "fill_g: \"lots\"", 1);
    match SessionFile::from_ron(&corrupt) {
        Err(FileError::Parse { line, .. }) => {
            let expected = text.lines().position(|l| l.contains("fill_g")).unwrap() + 1;
            assert_eq!(line, expected);
        }
        other => panic!("corrupt file gave {other:?}"),
    }
    assert!(matches!(SessionFile::from_ron(""), Err(FileError::Parse { .. })));
    let newer = text.replacen(&format!("format_version: {FORMAT_VERSION}"), "format_version: 99", 1);
    assert!(matches!(SessionFile::from_ron(&newer), Err(FileError::TooNew { found: 99 })));
    // a file whose records were edited no longer replays to its snapshots or goals
    let edited = text.replacen("accepted_g: Some(", "accepted_g: Some(1", 1);
    let f = SessionFile::from_ron(&edited).unwrap();
    assert!(matches!(f.restore(), Err(FileError::Session(_))), "tampered outcomes must be detected");
    let mut f = SessionFile::from_ron(&text).unwrap();
    f.record.trials[3].goal[0] += 1e-6;
    let err = f.restore().unwrap_err().to_string();
    assert!(err.contains("trial 3") && err.contains("goal"), "{err}");
}

/// The shipped example is in today's format: loading and saving it changes nothing.
#[test]
fn shipped_example_is_current_and_round_trips() {
    let text = include_str!("../sessions/example-session.ron");
    let file = SessionFile::from_ron(text).unwrap();
    assert_eq!(file.format_version, FORMAT_VERSION);
    assert_eq!(file.to_ron().unwrap(), text.trim_end_matches('\n'));
}

/// Regenerates `sessions/example-session.ron` with today's code from the configuration it
/// holds (run with `--ignored` after a change of the format or of what a session does;
/// then update the digest in the README and `ui/tests/session_cli.rs`).
#[test]
#[ignore]
fn write_example_session() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/sessions/example-session.ron");
    let old = SessionFile::from_ron(&std::fs::read_to_string(path).unwrap()).unwrap();
    let file = finished_file_with(old.config.clone());
    std::fs::write(path, file.to_ron().unwrap() + "\n").unwrap();
    println!("digest {:016x}", file.restore().unwrap().digest());
}

/// Out-of-range numbers in a session file are refused on load, naming the field: a time
/// that overflows, a PI² exponent that underflows every weight, a settle time of ages.
#[test]
fn out_of_range_numbers_are_refused_on_load_by_field() {
    let text = include_str!("../sessions/example-session.ron");
    let cases = [
        ("at_s: 7.533333333333333", "at_s: 1e400", "trials[0].readings[0].at_s"),
        ("at_s: 7.533333333333333", "at_s: -3.0", "trials[0].readings[0].at_s"),
        ("c: 10.0", "c: 1.8e19", "`c`"),
        ("settle_s: 1.0", "settle_s: 1e300", "scale.settle_s"),
        ("arm_ready_s: 30.0", "arm_ready_s: 1e300", "timeouts.arm_ready_s"),
        ("grams: Some(75.9)", "grams: Some(1e400)", "trials[0].readings[1].grams"),
    ];
    for (from, to, field) in cases {
        assert!(text.contains(from), "{from}");
        let bad = text.replacen(from, to, 1);
        match SessionFile::from_ron(&bad) {
            Ok(_) => panic!("{to} was accepted"),
            Err(e) => assert!(e.to_string().contains(field), "{to}: {e}"),
        }
    }
}
