//! The terminal UI without a terminal: screens rendered into ratatui's `TestBackend` and
//! compared with insta snapshots, key events fed to the app, device events pushed through
//! the runner's channel; and one end-to-end run in a real terminal (tmux).

use std::time::{Duration, Instant};

use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::fault::LinkCause;
use pourlab::session::file::SessionFile;
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{Action, Answer, Event, OperatorEvent, PromptKind, RobotEvent};
use pourlab::session::record::TrialStatus;
use pourlab::session::sim::{Harness, SimDevices, headless_operator};
use pourlab_hardware::runner::{self, Control, Pace, RunnerOptions};
use pourlab_hardware::storage::MemoryStorage;
use pourlab_ui::front::{Front, Replay};
use pourlab_ui::tui::TuiApp;
use ratatui::Terminal;
use ratatui::backend::TestBackend;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyEventKind, KeyModifiers};

const EXAMPLE: &str = include_str!("../../sessions/example-session.ron");

fn key(c: KeyCode) -> KeyEvent {
    KeyEvent::new(c, KeyModifiers::NONE)
}

fn screen(app: &TuiApp, w: u16, h: u16) -> Terminal<TestBackend> {
    let mut t = Terminal::new(TestBackend::new(w, h)).unwrap();
    t.draw(|f| app.draw(f)).unwrap();
    t
}

fn replay_of(file: SessionFile, n: usize) -> TuiApp {
    let mut r = Replay::new(file, "example".into()).unwrap();
    r.seek(n);
    TuiApp::new(Front::replay(r))
}

#[test]
fn main_screen_at_80x24_and_160x48() {
    let app = replay_of(SessionFile::from_ron(EXAMPLE).unwrap(), 12);
    insta::assert_snapshot!("main_80x24", screen(&app, 80, 24).backend());
    insta::assert_snapshot!("main_160x48", screen(&app, 160, 48).backend());
}

#[test]
fn help_overlay() {
    let mut app = replay_of(SessionFile::from_ron(EXAMPLE).unwrap(), 12);
    app.on_key(key(KeyCode::Char('?')));
    assert!(app.help);
    insta::assert_snapshot!("help_80x24", screen(&app, 80, 24).backend());
    app.on_key(key(KeyCode::Esc));
    assert!(!app.help);
}

/// A session whose scale lies at every reading: every trial is rejected, a gap.
#[test]
fn a_rejected_reading_is_shown_as_a_gap() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 1;
    cfg.sim.false_zero_one_in = 3;
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h.run(1_000_000);
    let file = h.session.to_file(h.now_s);
    assert!(file.record.trials.iter().any(|t| t.status == TrialStatus::Rejected), "some trial was rejected");
    let app = replay_of(file, 8);
    let t = screen(&app, 120, 36);
    let text = format!("{}", t.backend());
    assert!(text.contains("gap"), "the legend names the gaps");
    insta::assert_snapshot!("rejected_gap_120x36", t.backend());
}

#[test]
fn keys_move_the_replay_and_resize_is_just_another_draw() {
    let mut app = replay_of(SessionFile::from_ron(EXAMPLE).unwrap(), 24);
    for (k, n) in
        [(KeyCode::Home, 0), (KeyCode::Right, 1), (KeyCode::Right, 2), (KeyCode::End, 24), (KeyCode::Left, 23)]
    {
        app.on_key(key(k));
        assert_eq!(app.front.view().unwrap().costs.len(), n, "{k:?}");
    }
    // a release or repeat is not a press
    let mut release = key(KeyCode::Home);
    release.kind = KeyEventKind::Release;
    app.on_key(release);
    assert_eq!(app.front.view().unwrap().costs.len(), 23);
    let mut t = Terminal::new(TestBackend::new(80, 24)).unwrap();
    t.draw(|f| app.draw(f)).unwrap();
    t.backend_mut().resize(60, 20);
    t.draw(|f| app.draw(f)).unwrap();
    t.backend_mut().resize(200, 60);
    t.draw(|f| app.draw(f)).unwrap();
    assert!(format!("{}", t.backend()).contains("spilled per trial"));
    // q in a replay quits at once
    app.on_key(key(KeyCode::Char('q')));
    assert!(app.quit);
}

fn live(cfg: SessionConfig, pace: Pace) -> (TuiApp, MemoryStorage) {
    let storage = MemoryStorage::default();
    let devices = Box::new(SimDevices::new(&cfg));
    let handle = runner::spawn(
        Session::new(cfg).unwrap(),
        devices,
        Box::new(storage.clone()),
        RunnerOptions { pace, start: true },
    )
    .unwrap();
    (TuiApp::new(Front::live(handle, None, None)), storage)
}

fn wait(app: &mut TuiApp, what: &str, cond: impl Fn(&TuiApp) -> bool) {
    let t0 = Instant::now();
    loop {
        app.tick(0.01);
        if app.front.view().is_some() && cond(app) {
            return;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Keys answer prompts by their ids, the line editor enters a reading, and the footer
/// shows only the keys allowed now.
#[test]
fn keys_answer_prompts_and_only_allowed_keys_are_shown() {
    let mut cfg = SessionConfig::default();
    cfg.schedule.epochs = 1;
    cfg.sim.false_zero_one_in = 0;
    cfg.policy =
        Policy { auto_accept: false, on_flagged: FlaggedPolicy::Ask, auto_prepare: false, ..Policy::default() };
    let (mut app, storage) = live(cfg, Pace::AsFastAsPossible);
    let prompt_is =
        |a: &TuiApp, f: fn(&PromptKind) -> bool| a.front.view().unwrap().prompt.as_ref().is_some_and(|p| f(&p.kind));
    wait(&mut app, "the refill prompt", |a| prompt_is(a, |k| matches!(k, PromptKind::PrepareTrial { .. })));
    let text = format!("{}", screen(&app, 120, 36).backend());
    assert!(text.contains("b bottle refilled") && !text.contains("a accept"), "{text}");
    app.on_key(key(KeyCode::Char('a')));
    assert!(app.front.sent.is_empty(), "a key that is not allowed sends nothing");
    app.on_key(key(KeyCode::Char('b')));
    wait(&mut app, "the reading", |a| prompt_is(a, |k| matches!(k, PromptKind::DecideReading { .. })));
    let text = format!("{}", screen(&app, 120, 36).backend());
    assert!(text.contains("a accept") && text.contains("m enter a"), "{text}");
    // m opens the line editor; typed digits, Enter sends them as the reading (the scale's
    // value to the gram, so that it is not flagged as inconsistent with it)
    let Some(PromptKind::DecideReading { grams: Some(read), .. }) =
        app.front.view().unwrap().prompt.clone().map(|p| p.kind)
    else {
        panic!("no reading")
    };
    let typed = format!("{:.0}", read);
    app.on_key(key(KeyCode::Char('m')));
    for c in typed.chars() {
        app.on_key(key(KeyCode::Char(c)));
    }
    assert!(format!("{}", screen(&app, 80, 24).backend()).contains(&format!("{typed}_")));
    app.on_key(key(KeyCode::Enter));
    let Some(OperatorEvent::Answer { answer: Answer::EnterReading { grams }, .. }) = app.front.sent.last() else {
        panic!("{:?}", app.front.sent)
    };
    assert_eq!(grams.to_string(), typed);
    let typed_g: f64 = typed.parse().unwrap();
    wait(&mut app, "the trial's record", |a| a.front.view().unwrap().progress.trials_done == 1);
    let c = &app.front.view().unwrap().costs[0];
    assert_eq!(c.status, TrialStatus::Accepted);
    assert_eq!(c.cost_g, Some(190.0 - typed_g), "the typed value went into learning");
    // q asks while the session runs; any other key stays; y quits, aborting and saving
    app.on_key(key(KeyCode::Char('q')));
    assert!(app.confirm_quit && !app.quit);
    app.on_key(key(KeyCode::Char('n')));
    assert!(!app.confirm_quit && !app.quit);
    app.on_key(key(KeyCode::Char('q')));
    app.on_key(key(KeyCode::Char('y')));
    assert!(app.quit);
    let files = storage.files.lock().unwrap();
    assert_eq!(files.last().unwrap().status, pourlab::session::file::SessionStatus::Aborted);
}

/// A device event pushed through the runner's channel reaches the session and the screen
/// deterministically; `e` e-stops without asking.
#[test]
fn injected_device_events_reach_the_screen() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    let (mut app, _) = live(cfg, Pace::RealTime { speed: 20.0 });
    wait(&mut app, "motion", |a| a.front.view().unwrap().state == State::Moving);
    let cause = LinkCause::Silence { silent_s: 2.5 };
    app.front.control(Control::Inject(Event::Robot(RobotEvent::Disconnected { cause })));
    wait(&mut app, "the fault", |a| a.front.view().unwrap().state == State::Faulted);
    let text = format!("{}", screen(&app, 120, 36).backend());
    assert!(text.contains("FAULT robot disconnected") && text.contains("NOT CONNECTED"), "{text}");
    assert!(text.contains("lost: silence for 2.50 s"), "the cause is on the hardware panel: {text}");
    assert!(!app.front.view().unwrap().actions.contains(&Action::Stop));
    app.on_key(key(KeyCode::Char('e')));
    assert_eq!(app.front.sent.last(), Some(&OperatorEvent::EStop));
    app.on_key(KeyEvent::new(KeyCode::Char('c'), KeyModifiers::CONTROL));
    assert!(app.quit, "Ctrl-C exits (cleanly: the session is aborted and saved)");
}

/// `pourlab tui --demo` in a detached 120×40 tmux session shows the braille cost chart and
/// an advancing trial counter; `q` then `y` exits with status 0 and leaves a valid file.
/// Needs tmux (`.ci/run` installs it and sets `POURLAB_REQUIRE_TMUX`, under which a
/// missing tmux fails the test); elsewhere, without tmux, it says so and checks nothing.
#[test]
fn end_to_end_in_tmux() {
    if std::process::Command::new("tmux").arg("-V").output().is_err() {
        assert!(
            std::env::var_os("POURLAB_REQUIRE_TMUX").is_none(),
            "tmux is required here (POURLAB_REQUIRE_TMUX is set) but not installed"
        );
        eprintln!("tmux is not installed: skipping the end-to-end run (apt-get install tmux)");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let name = format!("pourlab-e2e-{}", std::process::id());
    let bin = env!("CARGO_BIN_EXE_pourlab");
    let exit = dir.path().join("exit");
    let cmd = format!("cd {} && {bin} tui --demo; echo $? > {}", dir.path().display(), exit.display());
    let tmux = |args: &[&str]| std::process::Command::new("tmux").args(args).output().unwrap();
    let o = tmux(&["new-session", "-d", "-s", &name, "-x", "120", "-y", "40", &cmd]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let capture = || String::from_utf8_lossy(&tmux(&["capture-pane", "-p", "-t", &name]).stdout).into_owned();
    let done = |s: &str| {
        s.split("done ").nth(1).and_then(|r| r.split('/').next()).and_then(|n| n.trim().parse::<usize>().ok())
    };
    let t0 = Instant::now();
    let mut first = None;
    let mut advanced = false;
    while t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(250));
        let s = capture();
        if let Some(n) = done(&s) {
            let f = *first.get_or_insert(n);
            if n > f && s.contains("spilled per trial") && s.chars().any(|c| ('\u{2801}'..='\u{28ff}').contains(&c)) {
                advanced = true;
                break;
            }
        }
    }
    let screen = capture();
    assert!(advanced, "no braille chart with an advancing trial counter within 10 s:\n{screen}");
    tmux(&["send-keys", "-t", &name, "q"]);
    std::thread::sleep(Duration::from_millis(500));
    assert!(capture().contains("Quit?"), "q asks while the session runs");
    tmux(&["send-keys", "-t", &name, "y"]);
    let t1 = Instant::now();
    while !exit.exists() && t1.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(100));
    }
    let _ = tmux(&["kill-session", "-t", &name]);
    assert_eq!(std::fs::read_to_string(&exit).unwrap().trim(), "0");
    let saved = dir.path().join("out/tui-demo-session.ron");
    let o = std::process::Command::new(bin).args(["check-session", saved.to_str().unwrap()]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("Aborted"));
}

/// The quit dialog names the command that continues the session, with its file; after
/// the screen closes the front end says where the session is saved and how far it got.
#[test]
fn quitting_names_the_file_and_the_command_that_continues_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("quit.ron");
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    let front = pourlab_ui::gui_cmd::live_front(Session::new(cfg).unwrap(), &out, 20.0).unwrap();
    let mut app = TuiApp::new(front);
    wait(&mut app, "a trial", |a| a.front.view().unwrap().progress.trials_done >= 1);
    app.on_key(key(KeyCode::Char('q')));
    let text = format!("{}", screen(&app, 120, 36).backend());
    let resume = format!("pourlab run --resume {} --sim", out.display());
    assert!(text.contains(&resume), "the dialog names the file: {text}");
    app.on_key(key(KeyCode::Char('y')));
    assert!(app.quit);
    app.front.close();
    let bye = app.front.farewell().unwrap();
    assert!(bye.starts_with("session Aborted after "), "{bye}");
    assert!(
        bye.contains(&format!("saved to {}", out.display())) && bye.contains(&format!("continue it: {resume}")),
        "{bye}"
    );
    let f = SessionFile::from_ron(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert_eq!(f.status, pourlab::session::file::SessionStatus::Aborted);
}

/// A replay shows what happened: the example session's trial 6 names its servo alarm on
/// the hardware panel, the log holds the record up to the trial shown, and the trial is
/// marked on the cost curve.
#[test]
fn a_replay_names_the_faults_logs_the_record_and_marks_the_curve() {
    let file = SessionFile::from_ron(EXAMPLE).unwrap();
    let sixth = file.record.trials.iter().position(|t| !t.faults.is_empty()).unwrap();
    let app = replay_of(file, sixth + 1);
    let view = app.front.view().unwrap();
    assert_eq!(view.fault_marks().len(), 1, "one trial with a fault so far");
    assert!(view.log.iter().any(|l| l.warn && l.text.starts_with("FAULT robot fault")), "{:?}", view.log);
    assert!(view.log.iter().all(|l| l.at_s <= view.costs.last().map_or(0.0, |_| f64::MAX)));
    let text = format!("{}", screen(&app, 160, 44).backend());
    assert!(text.contains("FAULT robot fault at"), "the fault is named on the panel: {text}");
    assert!(text.contains("with faults"), "the curve's title counts the trials with faults: {text}");
    assert_eq!(view.refused_reading_marks().len(), 2, "two false zeros so far");
    assert!(text.contains("magenta: 2 with refused readings"), "and those with refused readings: {text}");
}

/// A session with the PA-10 model in its gate: the hardware panel shows each joint's sweep
/// against its limits, the closest one and where, in replay as live.
#[test]
fn the_hardware_panel_shows_the_joints_against_their_limits() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 1;
    cfg.safety.arm = Some(Box::new(pourlab::kinematics::ArmModel::pa10()));
    let mut h = Harness::new(Session::new(cfg).unwrap(), headless_operator());
    h.feed(Event::Operator(OperatorEvent::Start)).unwrap();
    h.run(1_000_000);
    let app = replay_of(h.session.to_file(h.now_s), 8);
    let text = format!("{}", screen(&app, 200, 60).backend());
    assert!(text.contains("joints (this trial's trajectory):"), "{text}");
    for j in ["S1 ▕", "S2 ▕", "E1 ▕", "W2 ▕"] {
        assert!(text.contains(j), "{j} missing:\n{text}");
    }
    assert!(text.contains("closest to a limit:"), "{text}");
    assert!(text.contains("° to spare"), "{text}");
}
