//! The GUI through egui_kittest, without a GPU: widgets are found by their labels and
//! clicked, keys are pressed, and what reaches the session is checked in the runner's
//! snapshots and the saved files.

use std::time::{Duration, Instant};

use eframe::egui;
use egui_kittest::Harness;
use egui_kittest::kittest::{NodeT as _, Queryable};
use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::file::SessionFile;
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{Action, OperatorEvent, PromptKind};
use pourlab::session::record::TrialStatus;
use pourlab::session::sim::SimDevices;
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::storage::MemoryStorage;
use pourlab_ui::gui::{GuiApp, Replay, shortcuts};

const EXAMPLE: &str = include_str!("../../sessions/example-session.ron");

fn live(cfg: SessionConfig, pace: Pace) -> (Harness<'static, GuiApp>, MemoryStorage) {
    let storage = MemoryStorage::default();
    let devices = Box::new(SimDevices::new(&cfg));
    let handle = runner::spawn(
        Session::new(cfg).unwrap(),
        devices,
        Box::new(storage.clone()),
        RunnerOptions { pace, start: true },
    )
    .unwrap();
    let app = GuiApp::live(handle, None, None);
    let h = Harness::builder()
        .with_size(egui::vec2(1500.0, 950.0))
        .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app);
    (h, storage)
}

/// Steps the UI (the runner works on its own thread meanwhile) until `cond` holds.
fn step_until(h: &mut Harness<'_, GuiApp>, what: &str, cond: impl Fn(&GuiApp) -> bool) {
    let t0 = Instant::now();
    loop {
        h.step();
        if cond(h.state()) {
            return;
        }
        assert!(t0.elapsed() < Duration::from_secs(60), "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn interactive() -> SessionConfig {
    let mut cfg = SessionConfig::default();
    cfg.schedule.epochs = 1;
    cfg.policy = Policy { auto_accept: false, on_flagged: FlaggedPolicy::Ask, auto_prepare: true, ..Policy::default() };
    cfg
}

fn deciding(app: &GuiApp) -> bool {
    app.view().is_some_and(|v| matches!(v.prompt.as_ref().map(|p| &p.kind), Some(PromptKind::DecideReading { .. })))
}

#[test]
fn the_app_starts_and_a_demo_session_advances_when_stepped() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    let (mut h, _) = live(cfg, Pace::RealTime { speed: 400.0 });
    step_until(&mut h, "the first view", |a| a.view().is_some());
    h.get_by_label("E-STOP");
    h.get_by_label_contains("cost per trial");
    h.get_by_label_contains("value function");
    h.get_by_label_contains("side view of the pour");
    let before = h.state().view().unwrap().progress.trials_done;
    step_until(&mut h, "three more trials", |a| a.view().unwrap().progress.trials_done >= before + 3);
    let v = h.state().view().unwrap();
    assert!(v.costs.len() >= 3 && v.trial.is_some());
    h.state_mut().close();
}

/// A bad reading rejected with the button is recorded as rejected and drawn as a gap.
#[test]
fn a_bad_reading_rejected_with_the_button_is_a_gap() {
    let mut cfg = interactive();
    cfg.sim.false_zero_one_in = 1; // every reading is a (flagged) false zero
    let (mut h, storage) = live(cfg, Pace::AsFastAsPossible);
    step_until(&mut h, "a reading to decide", deciding);
    let v = h.state().view().unwrap().clone();
    let Some(PromptKind::DecideReading { flags, .. }) = v.prompt.as_ref().map(|p| &p.kind) else { unreachable!() };
    assert!(!flags.is_empty(), "the false zero is flagged");
    h.get_by_label_contains("flagged: zero");
    h.get_by_label("reject reading").click();
    step_until(&mut h, "the trial to be recorded", |a| a.view().unwrap().progress.trials_done == 1);
    let v = h.state().view().unwrap().clone();
    assert_eq!(v.costs[0].status, TrialStatus::Rejected);
    assert_eq!(v.costs[0].cost_g, None);
    assert!(pourlab_ui::front::cost_runs(&v.costs).is_empty(), "no line through a gap");
    let files = storage.files.lock().unwrap();
    let saved: &SessionFile = files.iter().rev().find(|f| !f.record.trials.is_empty()).unwrap();
    assert_eq!(saved.record.trials[0].status, TrialStatus::Rejected);
    drop(files);
    h.state_mut().close();
}

/// The e-stop button sends the stop in the very frame it is clicked; the session stops
/// the arm and waits for a person.
#[test]
fn an_e_stop_click_sends_the_stop_at_once() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 2;
    let (mut h, _) = live(cfg, Pace::RealTime { speed: 20.0 });
    step_until(&mut h, "motion", |a| a.view().is_some_and(|v| v.state == State::Moving));
    h.get_by_label("E-STOP").click();
    h.step();
    assert_eq!(h.state().front.sent.last(), Some(&OperatorEvent::EStop), "sent in the click's frame");
    step_until(&mut h, "the fault", |a| a.view().unwrap().state == State::Faulted);
    let v = h.state().view().unwrap();
    assert!(v.devices.arm.estop);
    assert!(matches!(v.prompt.as_ref().unwrap().kind, PromptKind::Fault { .. }));
    h.state_mut().close();
}

/// Every control is enabled exactly when the view model allows its action; an answer is
/// shown only while the prompt in force allows it.
#[test]
fn only_allowed_actions_are_offered() {
    let mut cfg = interactive();
    cfg.sim.false_zero_one_in = 0;
    let (mut h, _) = live(cfg, Pace::AsFastAsPossible);
    step_until(&mut h, "a reading to decide", deciding);
    h.step();
    let v = h.state().view().unwrap().clone();
    let mut checked = 0;
    for a in [
        Action::Start,
        Action::Pause,
        Action::Resume,
        Action::Stop,
        Action::Abort,
        Action::AcceptReading,
        Action::RejectReading,
        Action::RetryReading,
        Action::ConfirmReading,
        Action::SkipTrial,
        Action::RetryTrial,
        Action::RetrySave,
        Action::ContinueUnsaved,
        Action::BottleRefilled,
        Action::ResetEStop,
    ] {
        if a.is_answer() {
            let shown = h.query_by_label(a.label()).is_some();
            assert_eq!(shown, v.actions.contains(&a), "{a:?} shown (allowed: {:?})", v.actions);
        } else {
            let b = h.get_by_label(a.label());
            assert_eq!(!b.accesskit_node().is_disabled(), v.actions.contains(&a), "{a:?} (allowed: {:?})", v.actions);
        }
        checked += 1;
    }
    assert!(checked == 15 && v.actions.contains(&Action::AcceptReading) && !v.actions.contains(&Action::RetryTrial));
    // "enter reading" needs a value that is a weight
    assert!(h.get_by_label("enter reading").accesskit_node().is_disabled());
    h.get_by_role(egui::accesskit::Role::TextInput).click();
    h.step();
    h.get_by_role(egui::accesskit::Role::TextInput).type_text("120.5");
    h.step();
    h.step();
    assert_eq!(h.state().front.manual, "120.5");
    assert!(!h.get_by_label("enter reading").accesskit_node().is_disabled());
    h.state_mut().close();
}

/// The GUI replaying the shipped example session.
fn replay_example() -> Harness<'static, GuiApp> {
    let file = SessionFile::from_ron(EXAMPLE).unwrap();
    let app = GuiApp::replay(Replay::new(file, "example".into()).unwrap());
    Harness::builder().with_size(egui::vec2(1500.0, 950.0)).build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app)
}

/// The replay slider (and its step buttons and keys) move every view to trial n.
#[test]
fn the_replay_timeline_moves_the_views_to_trial_n() {
    let mut h = replay_example();
    h.step();
    assert_eq!(h.state().view().unwrap().costs.len(), 24);
    h.key_press(egui::Key::Home);
    h.step();
    assert_eq!(h.state().view().unwrap().costs.len(), 0);
    for _ in 0..5 {
        h.key_press(egui::Key::ArrowRight);
        h.step();
    }
    let v = h.state().view().unwrap().clone();
    assert_eq!(v.costs.len(), 5);
    assert_eq!(v.trial.as_ref().unwrap().index, 4, "trial 5's trajectory is shown");
    h.get_by_label("step >").click();
    h.step();
    h.step();
    assert_eq!(h.state().view().unwrap().costs.len(), 6);
    h.key_press(egui::Key::End);
    h.step();
    assert_eq!(h.state().view().unwrap().costs.len(), 24);
    assert!(h.state().view().unwrap().learner.field.is_some());
    // the timeline slider itself, set to trial 9 (the first trial of epoch 2)
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "trials shown").set_value_accesskit(9.0);
    h.step();
    h.step();
    let v = h.state().view().unwrap().clone();
    assert_eq!(v.costs.len(), 9);
    assert_eq!(v.epoch_tests.len(), 1, "epoch 1 ended with trial 8");
    assert_eq!(v.trial.as_ref().unwrap().index, 8);
}

/// A replay at the trial with the servo alarm (trial 6 of the example session): the fault
/// is named in the trial panel and in the log, and nothing live is offered — no e-stop,
/// no answers, no grams field, no device state.
#[test]
fn a_replay_names_the_fault_and_offers_nothing_live() {
    let mut h = replay_example();
    h.step();
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "trials shown").set_value_accesskit(6.0);
    h.step();
    h.step();
    let v = h.state().view().unwrap().clone();
    let t = v.trial.as_ref().unwrap();
    assert_eq!(t.index, 5);
    let line = t.fault_lines().into_iter().next().expect("trial 6 holds the servo alarm");
    assert!(line.contains("servo alarm"), "{line}");
    h.get_by_label(&line);
    assert!(v.log.iter().any(|l| l.text.contains("servo alarm")), "the log of the record names it");
    h.get_by_label("replay: no devices, nothing moves");
    // the curve marks the trial with the fault and the trials whose readings were refused
    assert_eq!(v.fault_marks().len(), 1);
    assert_eq!(v.refused_reading_marks().iter().map(|m| m.0).collect::<Vec<_>>(), vec![1.0, 5.0], "false zeros");
    h.get_by_label("• trial with faults");
    h.get_by_label("o reading refused (read again or rejected)");
    for live in ["E-STOP", "reset e-stop", "accept reading", "enter reading", "arm", "scale", "operator"] {
        assert!(h.query_by_label(live).is_none(), "`{live}` is shown in a replay");
    }
}

/// The keys of the help overlay do what it says.
#[test]
fn keyboard_shortcuts_do_what_the_overlay_says() {
    let mut cfg = interactive();
    cfg.sim.false_zero_one_in = 0;
    let (mut h, _) = live(cfg, Pace::AsFastAsPossible);
    step_until(&mut h, "a reading to decide", deciding);
    // ? opens the overlay, listing every shortcut; Esc closes it
    h.key_press(egui::Key::Questionmark);
    h.step();
    h.step();
    h.get_by_label("Keyboard shortcuts");
    for (_, what) in shortcuts() {
        h.get_by_label(what);
    }
    h.key_press(egui::Key::Escape);
    h.step();
    h.step();
    assert!(h.query_by_label("Keyboard shortcuts").is_none());
    // T reads again, A accepts (the answer to the new prompt: the old one is stale)
    let first = h.state().view().unwrap().prompt.as_ref().unwrap().id;
    h.key_press(egui::Key::T);
    h.step();
    assert!(matches!(
        h.state().front.sent.last(),
        Some(OperatorEvent::Answer { answer: pourlab::session::protocol::Answer::RetryReading, .. })
    ));
    step_until(&mut h, "the second reading", |a| {
        deciding(a) && a.view().unwrap().prompt.as_ref().is_some_and(|p| p.id != first)
    });
    h.key_press(egui::Key::A);
    h.step();
    assert!(matches!(
        h.state().front.sent.last(),
        Some(OperatorEvent::Answer { answer: pourlab::session::protocol::Answer::AcceptReading, .. })
    ));
    step_until(&mut h, "the accepted trial", |a| a.view().unwrap().progress.trials_done == 1);
    assert_eq!(h.state().view().unwrap().costs[0].status, TrialStatus::Accepted);
    // Space pauses; E e-stops
    h.key_press(egui::Key::Space);
    h.step();
    assert_eq!(h.state().front.sent.last(), Some(&OperatorEvent::Pause));
    h.key_press(egui::Key::E);
    h.step();
    assert_eq!(h.state().front.sent.last(), Some(&OperatorEvent::EStop));
    h.state_mut().close();
}

/// With the PA-10 model in the gate, the replay's hardware panel has the joint bars and
/// the summary of the joint closest to a limit.
#[test]
fn the_hardware_panel_shows_the_joints_against_their_limits() {
    let mut cfg = SessionConfig { policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 1;
    cfg.safety.arm = Some(Box::new(pourlab::kinematics::ArmModel::pa10()));
    let mut s = pourlab::session::sim::Harness::new(
        pourlab::session::machine::Session::new(cfg).unwrap(),
        pourlab::session::sim::headless_operator(),
    );
    s.feed(pourlab::session::protocol::Event::Operator(pourlab::session::protocol::OperatorEvent::Start)).unwrap();
    s.run(1_000_000);
    let app = GuiApp::replay(Replay::new(s.session.to_file(s.now_s), "joints".into()).unwrap());
    let mut h = Harness::builder()
        .with_size(egui::vec2(1500.0, 950.0))
        .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app);
    h.step();
    h.get_by_label("joints (this trial's trajectory)");
    h.get_by_label_contains("closest to a limit:");
    assert_eq!(h.query_all_by_label_contains("° to a limit").count(), 7, "one row per joint");
}

/// The value-function legend lists a current goal only while goals are learned: once goal
/// learning has ended every trial runs at the best goal, and no "current goal" is drawn.
#[test]
fn the_value_function_legend_lists_a_current_goal_only_while_goals_are_learned() {
    let mut cfg: SessionConfig = ron::from_str(include_str!("../../sessions/sim-robot-pi2-cma.ron")).unwrap();
    cfg.policy = Policy::headless();
    cfg.schedule.epochs = 3;
    cfg.schedule.goal_epochs = 2;
    let h = pourlab::session::sim::Harness::headless_to_end(Session::new(cfg).unwrap()).unwrap();
    assert_eq!(h.session.state(), State::Finished);
    let file = h.session.to_file(h.now_s);
    let app = GuiApp::replay(Replay::new(file, "goal learning ends".into()).unwrap());
    let mut h = Harness::builder()
        .with_size(egui::vec2(1500.0, 950.0))
        .build_ui_state(|ui, app: &mut GuiApp| app.frame(ui), app);
    h.step();
    assert!(h.state().view().unwrap().learner.current_goal.is_none(), "after the goal epochs");
    assert!(h.query_by_label("• current goal").is_none(), "no current goal in the legend after goal learning");
    h.get_by_label("• best goal");
    h.key_press(egui::Key::Home);
    h.step();
    h.step();
    assert!(h.state().view().unwrap().learner.current_goal.is_some(), "at the start goals are learned");
    h.get_by_label("• current goal");
}
