//! `pourlab run`, `run --resume` and `check-session` end to end.

use std::path::Path;
use std::process::{Command, Output};

use pourlab::session::file::{SessionFile, SessionStatus};

fn pourlab(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pourlab")).args(args).output().expect("binary runs")
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "stderr: {}\nstdout: {}",
        String::from_utf8_lossy(&o.stderr),
        String::from_utf8_lossy(&o.stdout)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

const CONFIG: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/sim-robot.ron");
const EXAMPLE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../sessions/example-session.ron");

fn digest_of(stdout: &str) -> String {
    stdout
        .split("digest ")
        .nth(1)
        .expect("a digest is printed")
        .split(|c: char| !c.is_ascii_hexdigit())
        .next()
        .unwrap()
        .to_string()
}

#[test]
fn headless_run_prints_a_line_per_trial_and_check_session_agrees() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.ron");
    let out_s = out.to_str().unwrap();
    let text = ok(&pourlab(&["run", "--config", CONFIG, "--out", out_s, "--sim", "--auto-accept", "--epochs", "2"]));
    assert_eq!(text.lines().filter(|l| l.starts_with("trial ")).count(), 16, "{text}");
    let run_digest = digest_of(&text);
    let check = ok(&pourlab(&["check-session", out_s, "--digest"]));
    assert!(check.contains("trials 16"), "{check}");
    assert_eq!(digest_of(&check), run_digest);
}

/// What a kill leaves behind — the autosave after some trial — resumes from the file
/// alone and ends with the same learners as the uninterrupted run.
#[test]
fn resume_from_a_cut_file_matches_the_uninterrupted_run() {
    let dir = tempfile::tempdir().unwrap();
    let full = dir.path().join("full.ron");
    let text = ok(&pourlab(&[
        "run",
        "--config",
        CONFIG,
        "--out",
        full.to_str().unwrap(),
        "--sim",
        "--auto-accept",
        "--epochs",
        "2",
        "--quiet",
    ]));
    let full_digest = digest_of(&text);
    let file = SessionFile::from_ron(&std::fs::read_to_string(&full).unwrap()).unwrap();
    for keep in [0usize, 3, 7, 8, 13] {
        let mut cut = file.clone();
        cut.record.trials.truncate(keep);
        cut.snapshots.retain(|s| s.after_trial < keep);
        cut.status = SessionStatus::Running;
        let path = dir.path().join(format!("cut{keep}.ron"));
        std::fs::write(&path, cut.to_ron().unwrap()).unwrap();
        let text = ok(&pourlab(&["run", "--resume", path.to_str().unwrap(), "--sim", "--auto-accept", "--quiet"]));
        assert!(text.contains(&format!("after {keep} trials")), "{text}");
        assert_eq!(digest_of(&text), full_digest, "resumed after {keep} trials");
        // the resumed run saved into the same file
        let resumed = SessionFile::from_ron(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(resumed.record.trials.len(), 16);
        assert_eq!(resumed.status, SessionStatus::Finished);
        // `--auto-accept` rebuilds the session with the changed policy: the whole record
        // goes with it, the devices' connections and the ignored events included
        assert!(!cut.record.connections.is_empty(), "the premise: the cut file records connections");
        assert!(resumed.record.connections.starts_with(&cut.record.connections), "connections kept");
        assert!(resumed.record.ignored.starts_with(&cut.record.ignored), "ignored events kept");
        assert!(resumed.record.session_decisions.starts_with(&cut.record.session_decisions));
    }
}

#[test]
fn shipped_example_session_replays_to_its_digest_and_exports() {
    let dir = tempfile::tempdir().unwrap();
    let csv = dir.path().join("trials.csv");
    let png = dir.path().join("costs.png");
    let check = ok(&pourlab(&[
        "check-session",
        EXAMPLE,
        "--digest",
        "--csv",
        csv.to_str().unwrap(),
        "--png",
        png.to_str().unwrap(),
    ]));
    assert!(check.contains("faults 1"), "{check}");
    assert_eq!(digest_of(&check), "aedb3578ab79944e", "the example no longer replays to the recorded learners");
    let text = std::fs::read_to_string(&csv).unwrap();
    assert!(text.starts_with("trial,epoch,kind,status,goal_y_m"));
    assert_eq!(text.lines().count(), 25);
    assert_eq!(text.lines().nth(6).unwrap().split(',').nth(11), Some("1"), "trial 6 had the servo alarm");
    assert_eq!(&std::fs::read(&png).unwrap()[1..4], b"PNG");
}

#[test]
fn bad_session_files_and_options_give_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(EXAMPLE).unwrap();
    let cut = dir.path().join("cut.ron");
    std::fs::write(&cut, &text[..text.len() / 3]).unwrap();
    let o = pourlab(&["check-session", cut.to_str().unwrap()]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cut.ron: line ") && err.contains("column"), "{err}");
    assert!(!err.contains("panicked"));
    let o = pourlab(&["run", "--config", CONFIG, "--out", dir.path().join("x.ron").to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--sim"));
    let bad_cfg = dir.path().join("bad.ron");
    std::fs::write(&bad_cfg, "(fill_g: -5.0)").unwrap();
    let o = pourlab(&["run", "--config", bad_cfg.to_str().unwrap(), "--out", "x.ron", "--sim"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("fill_g"), "{}", String::from_utf8_lossy(&o.stderr));
    let o = pourlab(&["run", "--resume", EXAMPLE, "--sim"]);
    assert!(String::from_utf8_lossy(&o.stderr).contains("finished"), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(Path::new(EXAMPLE).exists(), "the shipped file was not touched");
}

fn pourlab_with_stdin(args: &[&str], stdin: &str) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(args)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("binary runs");
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    child.wait_with_output().unwrap()
}

/// Without `--auto-accept` the terminal is the operator: Enter when the trial is
/// prepared, `a` to accept a reading, `r` to reject one. End of input aborts; the file then
/// says so, and `run --resume` continues it.
#[test]
fn terminal_operator_drives_a_session_and_end_of_input_aborts_resumably() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("op.ron");
    let out_s = out.to_str().unwrap();
    // 3 trials answered, then the input ends (at 40× the simulated robot's real time)
    let args = ["run", "--config", CONFIG, "--out", out_s, "--sim", "--epochs", "1", "--speed", "40"];
    let o = pourlab_with_stdin(&args, "\na\nzz\n\na\n\nr\n");
    let text = ok(&o);
    assert!(text.contains("refill the bottle"), "{text}");
    assert!(text.contains("`zz` is not an answer here"), "a non-answer is asked again, not taken: {text}");
    // the hint names the binary that ran (`pourlab` is not on PATH here)
    let hint = format!("resume with `{} run --resume {out_s}", env!("CARGO_BIN_EXE_pourlab"));
    assert!(text.contains("aborted after 3 trials") && text.contains(&hint), "{text}");
    let f = SessionFile::from_ron(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(f.record.trials.len(), 3);
    assert_eq!(f.record.trials[2].status, pourlab::session::record::TrialStatus::Rejected);
    assert_eq!(f.status, SessionStatus::Aborted, "end of input is an abort, not the end");
    // the operator's think time is in the record: every decision after its prompt
    for t in &f.record.trials {
        for d in &t.decisions {
            let asked = d.prompted_at_s.expect("answered a prompt");
            assert!(d.at_s >= asked, "{d:?}");
        }
    }
    // and the aborted session resumes
    let o = pourlab(&["run", "--resume", out_s, "--sim", "--auto-accept", "--quiet"]);
    let text = ok(&o);
    assert!(text.contains("resuming") && text.contains("finished: 8 trials"), "{text}");
}

/// An unwritable `--out` stops the session before the arm moves at all.
#[test]
fn unwritable_out_stops_before_any_motion() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("no-such-dir").join("s.ron");
    let o = pourlab(&["run", "--config", CONFIG, "--out", out.to_str().unwrap(), "--sim", "--auto-accept"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no-such-dir") && err.contains("stopped before the next motion (0 trials done)"), "{err}");
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("aborted after 0 trials") && text.contains("failed"), "{text}");
}

/// Plain `pourlab` (the README's run command) runs the demo session and saves it.
#[test]
fn plain_pourlab_runs_the_demo_session() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_pourlab")).current_dir(dir.path()).output().unwrap();
    let text = ok(&o);
    assert_eq!(text.lines().filter(|l| l.starts_with("epoch ")).count(), 4, "{text}");
    let f = SessionFile::from_ron(&std::fs::read_to_string(dir.path().join("out/demo-session.ron")).unwrap()).unwrap();
    assert_eq!(f.record.trials.len(), 32);
    assert_eq!(f.status, SessionStatus::Finished);
}

/// Ctrl-C (SIGINT) during a headless run's motion is an operator abort: the motion is
/// stopped, the interrupted attempt is in the file, the run exits with 130 naming the
/// resume command, and `--resume` finishes the session.
#[cfg(unix)]
#[test]
fn ctrl_c_mid_motion_saves_the_interrupted_attempt_and_resume_finishes() {
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.ron");
    let out_s = out.to_str().unwrap();
    // real time, so that the first trial's 5 s motion is under way when the signal comes
    let child = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["run", "--config", CONFIG, "--out", out_s, "--sim", "--auto-accept", "--epochs", "1", "--speed", "1"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while !out.exists() {
        assert!(t0.elapsed() < Duration::from_secs(60), "the run never saved");
        std::thread::sleep(Duration::from_millis(20));
    }
    // the first save comes before the first trial: tare 0.5 s, upload, then 5 s of motion
    std::thread::sleep(Duration::from_millis(2500));
    let killed = Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let o = child.wait_with_output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "stdout: {stdout}\nstderr: {stderr}");
    assert!(stdout.contains(&format!("pourlab run --resume {out_s}")), "{stdout}");
    let f = SessionFile::from_ron(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(f.status, SessionStatus::Aborted);
    assert_eq!(f.record.trials.len(), 0, "interrupted in the first trial");
    assert_eq!(f.record.interrupted.len(), 1, "the interrupted attempt is in the file");
    let resumed = ok(&pourlab(&["run", "--resume", out_s, "--sim", "--auto-accept"]));
    assert!(resumed.contains("finished"), "{resumed}");
    let f = SessionFile::from_ron(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(f.status, SessionStatus::Finished);
    assert_eq!(f.record.interrupted.len(), 1, "the interrupted attempt stays in the record");
}

/// `check-session` counts every fault in the file: of trials, of interrupted attempts and
/// outside any trial.
#[test]
fn check_session_counts_the_faults_of_interrupted_attempts() {
    let mut f = SessionFile::from_ron(&std::fs::read_to_string(EXAMPLE).unwrap()).unwrap();
    let with_fault = f.record.trials.iter().find(|t| !t.faults.is_empty()).unwrap().clone();
    let in_trials: usize = f.record.trials.iter().map(|t| t.faults.len()).sum();
    f.record.interrupted.push(with_fault.clone());
    f.record.session_faults.push(pourlab::session::record::FaultRecord {
        at_s: 812.5,
        kind: pourlab::session::fault::FaultKind::RobotDisconnected,
        message: "connection to the robot bridge lost".into(),
        cause: Some(pourlab::session::fault::LinkCause::Silence { silent_s: 0.52 }),
    });
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("s.ron");
    std::fs::write(&p, f.to_ron().unwrap()).unwrap();
    let text = ok(&pourlab(&["check-session", p.to_str().unwrap()]));
    let expected = in_trials + with_fault.faults.len() + f.record.session_faults.len();
    assert!(text.contains(&format!("faults {expected}")), "{text}");
    // a lost link's typed cause is counted and shown
    assert!(
        text.contains("links lost by cause: silence 1 (first: robot disconnected at 812.5 s: silence for 0.52 s"),
        "{text}"
    );
}

/// `check-session` names every fault kind and every reading error the file holds (the
/// example: a servo alarm in trial 6, a scale timeout in trial 12).
#[test]
fn check_session_names_fault_kinds_and_reading_errors() {
    let text = ok(&pourlab(&["check-session", EXAMPLE]));
    assert!(text.contains("faults by kind: robot fault 1"), "{text}");
    assert!(text.contains("reading errors 1: reading deadline passed"), "{text}");
}

/// `q` typed while the arm moves in an interactive `run` aborts at once: the motion is cut
/// short (the attempt ends before the trajectory could have finished, with no reading),
/// the interrupted attempt is in the file, and the exit names the command that continues.
#[test]
fn q_during_a_motion_stops_it_at_once_and_the_file_says_so() {
    use std::io::Write as _;
    use std::time::{Duration, Instant};
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s.ron");
    let out_s = out.to_str().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        .args(["run", "--config", CONFIG, "--out", out_s, "--sim", "--epochs", "1", "--speed", "1"])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let seen = std::sync::Arc::new(std::sync::Mutex::new(String::new()));
    let reader = {
        let (seen, mut pipe) = (seen.clone(), child.stdout.take().unwrap());
        std::thread::spawn(move || {
            let mut buf = [0u8; 256];
            while let Ok(n) = std::io::Read::read(&mut pipe, &mut buf) {
                if n == 0 {
                    break;
                }
                seen.lock().unwrap().push_str(&String::from_utf8_lossy(&buf[..n]));
            }
        })
    };
    let wait_for = |what: &str| {
        let t0 = Instant::now();
        while !seen.lock().unwrap().contains(what) {
            assert!(t0.elapsed() < Duration::from_secs(60), "never printed {what:?}: {}", seen.lock().unwrap());
            std::thread::sleep(Duration::from_millis(10));
        }
    };
    let mut stdin = child.stdin.take().unwrap();
    // the first trial asks to prepare: Enter; then tare 0.5 s, upload, 5 s of motion
    wait_for("press Enter");
    writeln!(stdin).unwrap();
    wait_for("moving");
    writeln!(stdin, "q").unwrap();
    let status = child.wait().unwrap();
    reader.join().unwrap();
    let stdout = seen.lock().unwrap().clone();
    assert!(status.success() || status.code() == Some(1), "{stdout}");
    assert!(stdout.contains("aborting: the motion stops"), "{stdout}");
    assert!(stdout.contains(&format!("pourlab run --resume {out_s}")), "{stdout}");
    let f = SessionFile::from_ron(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(f.status, SessionStatus::Aborted, "{stdout}");
    assert_eq!(f.record.trials.len(), 0, "{stdout}");
    let t = &f.record.interrupted[0];
    assert!(t.readings.is_empty(), "no reading of a stopped pour: {:?}", t.readings);
    // the trial was planned at started_s; tare + upload + the whole motion take 5.55 s
    assert!(
        t.finished_s - t.started_s < 5.5,
        "aborted at {} s, after the motion could have ended",
        t.finished_s - t.started_s
    );
}
