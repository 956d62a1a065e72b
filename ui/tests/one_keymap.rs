//! One keymap, three front ends: the same keys typed at the same prompts in the GUI
//! (egui_kittest key presses), the TUI (key events) and the terminal prompts of `pourlab
//! run` (lines on its stdin) make the same session — the same trials, decisions and
//! learners (the digest `pourlab run` prints).

use std::io::Write;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use eframe::egui;
use egui_kittest::Harness;
use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::machine::Session;
use pourlab::session::protocol::PromptKind;
use pourlab::session::sim::SimDevices;
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::storage::MemoryStorage;
use pourlab_ui::front::Front;
use pourlab_ui::gui::GuiApp;
use pourlab_ui::tui::TuiApp;
use ratatui::crossterm::event::{KeyCode, KeyEvent, KeyModifiers};

/// What the operator types, prompt by prompt: refill and accept, read again then accept,
/// reject, and so on for the eight trials of one epoch.
const SCRIPT: [(char, &str); 17] = [
    ('b', "prepare"),
    ('a', "reading"),
    ('b', "prepare"),
    ('t', "reading"),
    ('a', "reading"),
    ('b', "prepare"),
    ('r', "reading"),
    ('b', "prepare"),
    ('a', "reading"),
    ('b', "prepare"),
    ('a', "reading"),
    ('b', "prepare"),
    ('t', "reading"),
    ('a', "reading"),
    ('b', "prepare"),
    ('a', "reading"),
    ('b', "prepare"),
];

/// The last answer, after the script: the eighth trial's reading.
const LAST: char = 'a';

fn config() -> SessionConfig {
    let mut cfg = SessionConfig::default();
    cfg.schedule.epochs = 1;
    cfg.sim.false_zero_one_in = 0;
    cfg.policy =
        Policy { auto_accept: false, on_flagged: FlaggedPolicy::Ask, auto_prepare: false, ..Policy::default() };
    cfg
}

fn kind_word(k: &PromptKind) -> &'static str {
    match k {
        PromptKind::PrepareTrial { .. } => "prepare",
        PromptKind::DecideReading { .. } => "reading",
        PromptKind::ConfirmReading { .. } => "confirm",
        PromptKind::Fault { .. } => "fault",
    }
}

/// The keys in order, each with the prompt it answers.
fn keys() -> Vec<(char, &'static str)> {
    SCRIPT.iter().copied().chain([(LAST, "reading")]).collect()
}

/// The digest of the last file a front end's session saved.
fn digest_of(storage: &MemoryStorage) -> String {
    let files = storage.files.lock().unwrap();
    let file = files.last().expect("saved");
    format!("{:016x}", file.restore().unwrap().digest())
}

fn runner(cfg: &SessionConfig, storage: &MemoryStorage) -> pourlab_hardware::runner::RunnerHandle {
    runner::spawn(
        Session::new(cfg.clone()).unwrap(),
        Box::new(SimDevices::new(cfg)),
        Box::new(storage.clone()),
        RunnerOptions { pace: Pace::AsFastAsPossible, start: true },
    )
    .unwrap()
}

fn finished(front: &Front) -> bool {
    front.snapshot().is_some_and(|s| s.runner.done)
}

/// Types the script into a front end: `poll` refreshes it and returns the prompt in force
/// (id, kind); `press` types one key.
fn drive(mut poll: impl FnMut() -> (Option<(u64, &'static str)>, bool), mut press: impl FnMut(char)) {
    let mut answered: Option<u64> = None;
    for (k, want) in keys() {
        let t0 = Instant::now();
        loop {
            assert!(t0.elapsed() < Duration::from_secs(60), "no `{want}` prompt for `{k}`");
            if let (Some((id, kind)), _) = poll()
                && Some(id) != answered
            {
                assert_eq!(kind, want, "the prompt before `{k}`");
                press(k);
                answered = Some(id);
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let t0 = Instant::now();
    while !poll().1 {
        assert!(t0.elapsed() < Duration::from_secs(60), "the session did not finish");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn tui_digest() -> String {
    let storage = MemoryStorage::default();
    let app = std::cell::RefCell::new(TuiApp::new(Front::live(runner(&config(), &storage), None, None)));
    drive(
        || {
            let mut a = app.borrow_mut();
            a.tick(0.01);
            let v = a.front.view().cloned();
            let prompt = v.as_ref().and_then(|v| v.prompt.as_ref().map(|p| (p.id.0, kind_word(&p.kind))));
            (prompt, finished(&a.front))
        },
        |c| app.borrow_mut().on_key(KeyEvent::new(KeyCode::Char(c), KeyModifiers::NONE)),
    );
    digest_of(&storage)
}

fn gui_digest() -> String {
    let storage = MemoryStorage::default();
    let app = GuiApp::live(runner(&config(), &storage), None, None);
    let h = std::cell::RefCell::new(
        Harness::builder()
            .with_size(egui::vec2(1500.0, 950.0))
            .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app),
    );
    drive(
        || {
            let mut h = h.borrow_mut();
            h.step();
            let v = h.state().view().cloned();
            let prompt = v.as_ref().and_then(|v| v.prompt.as_ref().map(|p| (p.id.0, kind_word(&p.kind))));
            (prompt, finished(&h.state().front))
        },
        |c| {
            let key = egui::Key::from_name(&c.to_ascii_uppercase().to_string()).expect("a letter key");
            let mut h = h.borrow_mut();
            h.key_press(key);
            h.step();
        },
    );
    digest_of(&storage)
}

fn terminal_digest() -> String {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("cfg.ron");
    std::fs::write(&cfg, ron::ser::to_string(&config()).unwrap()).unwrap();
    let out = dir.path().join("s.ron");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pourlab"))
        // as fast as possible, as the GUI's and the TUI's runners here
        .args(["run", "--config", cfg.to_str().unwrap(), "--out", out.to_str().unwrap(), "--sim", "--quiet"])
        .args(["--speed", "0"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let typed: String = keys().iter().map(|(k, _)| format!("{k}\n")).collect();
    child.stdin.take().unwrap().write_all(typed.as_bytes()).unwrap();
    let o = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{text}{}", String::from_utf8_lossy(&o.stderr));
    // every question is asked on one line with its answer: the summary follows the last
    let at = text.find("finished:").unwrap_or_else(|| panic!("{text}"));
    text[at..].split("digest ").nth(1).and_then(|r| r.split(',').next()).unwrap().to_string()
}

#[test]
fn the_same_keys_in_the_gui_the_tui_and_the_terminal_make_the_same_session() {
    let (gui, tui, terminal) = (gui_digest(), tui_digest(), terminal_digest());
    assert_eq!(gui, tui, "GUI and TUI");
    assert_eq!(tui, terminal, "TUI and the terminal prompts");
}
