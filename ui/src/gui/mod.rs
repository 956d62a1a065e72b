//! The operator GUI (eframe with the glow renderer, egui, egui_plot).
//!
//! It draws the core's [`SessionView`] and nothing else: live, the view comes from the
//! runner's latest snapshot (the session and its devices run on the runner's worker
//! thread; the UI thread never blocks on them); in replay, from the timeline of a saved
//! file. A click or key becomes an operator event sent to the runner, answered prompts
//! carry their prompt's id, and a button is enabled only when the view lists its action.

pub mod views;

use std::path::PathBuf;
use std::time::Duration;

use eframe::egui::{self, Color32, Key, RichText, Ui};
use pourlab::session::protocol::{Action, Flag, PromptKind};
use pourlab::session::view::{CostPoint, Phase, SessionView};
use pourlab_hardware::runner::{Control, RunnerHandle};

pub use crate::front::{DEMO_SPEED, Front, Replay, SPEEDS, Source, speed_label};

/// Keyboard shortcuts, as the help overlay shows them: the GUI's own, then the action keys
/// every front end shares ([`crate::front::ACTION_KEYS`], but `m`: the grams field is in
/// the panel).
pub fn shortcuts() -> Vec<(String, &'static str)> {
    let mut v: Vec<(String, &'static str)> = [
        ("Space", "pause / resume (replay: play / pause)"),
        ("N", "step one trial (when paused)"),
        ("← / →", "replay: previous / next trial"),
        ("Home / End", "replay: first / last trial"),
    ]
    .iter()
    .map(|(k, w)| (k.to_string(), *w))
    .collect();
    v.extend(
        crate::front::ACTION_KEYS
            .iter()
            .filter(|(c, _, _)| *c != 'm')
            .map(|(c, _, what)| (c.to_ascii_uppercase().to_string(), *what)),
    );
    v.extend([("?".to_string(), "this help"), ("Esc".to_string(), "close this help")]);
    v
}

/// The GUI's own small state (what the shared [`Front`] does not hold).
#[derive(Default)]
pub struct UiState {
    /// The help overlay is open.
    pub help: bool,
    /// A second session's cost curve to compare with.
    pub compare: Option<(String, Vec<CostPoint>)>,
    /// Animation step of the side view in replay.
    pub anim_step: usize,
}

/// The eframe app that [`run`] opens: the shared [`Front`] plus the GUI's own [`UiState`].
pub struct GuiApp {
    /// The view source and the actions (shared with the TUI).
    pub front: Front,
    /// The GUI's own state.
    pub ui: UiState,
}

impl GuiApp {
    /// A GUI for a session running on `handle`, saved to `out`.
    pub fn live(handle: RunnerHandle, out: Option<PathBuf>, speed: Option<f64>) -> Self {
        Self { front: Front::live(handle, out, speed), ui: UiState::default() }
    }

    /// A GUI replaying `replay`.
    pub fn replay(replay: Replay) -> Self {
        Self { front: Front::replay(replay), ui: UiState::default() }
    }

    /// The view drawn now.
    pub fn view(&self) -> Option<&SessionView> {
        self.front.view()
    }

    /// Ends the session's run (see [`Front::close`]).
    pub fn close(&mut self) {
        self.front.close();
    }

    fn keys(&mut self, ui: &mut Ui) {
        let typing = ui.ctx().memory(|m| m.focused().is_some());
        let pressed = |ui: &mut Ui, k: Key| ui.input_mut(|i| i.consume_key(egui::Modifiers::NONE, k));
        if ui.input_mut(|i| i.consume_key(egui::Modifiers::SHIFT, Key::Questionmark)) || pressed(ui, Key::Questionmark)
        {
            self.ui.help = !self.ui.help;
        }
        if pressed(ui, Key::Escape) {
            self.ui.help = false;
        }
        if typing {
            return;
        }
        if pressed(ui, Key::Space) {
            self.front.toggle_pause();
        }
        // the one keymap (the grams are typed into the panel's field, so no `m` here)
        let prompt = self.view().and_then(|v| v.prompt.as_ref().map(|p| p.kind.clone()));
        for (c, _, _) in crate::front::ACTION_KEYS.iter().filter(|(c, _, _)| *c != 'm') {
            if let Some(k) = Key::from_name(&c.to_ascii_uppercase().to_string())
                && pressed(ui, k)
                && let Some(a) = crate::front::action_of_key(*c, prompt.as_ref())
            {
                self.front.act(a);
            }
        }
        if pressed(ui, Key::N) {
            self.front.step_trial();
        }
        if pressed(ui, Key::ArrowLeft) {
            self.front.seek(|n, _| n.saturating_sub(1));
        }
        if pressed(ui, Key::ArrowRight) {
            self.front.seek(|n, _| n + 1);
        }
        if pressed(ui, Key::Home) {
            self.front.seek(|_, _| 0);
        }
        if pressed(ui, Key::End) {
            self.front.seek(|_, len| len);
        }
    }

    /// One frame: keys, panels, views.
    pub fn frame(&mut self, ui: &mut Ui) {
        self.front.refresh();
        self.keys(ui);
        let now = ui.input(|i| i.time);
        if self.front.play(now) {
            ui.ctx().request_repaint_after(Duration::from_millis(30));
        }
        if matches!(self.front.source, Source::Replay(_)) {
            self.ui.anim_step = self.ui.anim_step.wrapping_add(4);
        }
        egui::Panel::top("controls").show(ui, |ui| self.controls(ui));
        egui::Panel::right("hardware").resizable(true).default_size(330.0).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| self.hardware_panel(ui));
        });
        egui::CentralPanel::default().show(ui, |ui| self.central(ui));
        if self.ui.help {
            let mut open = true;
            egui::Window::new("Keyboard shortcuts").open(&mut open).collapsible(false).show(ui.ctx(), |ui| {
                egui::Grid::new("keys").striped(true).show(ui, |ui| {
                    for (k, what) in shortcuts() {
                        ui.monospace(k);
                        ui.label(what);
                        ui.end_row();
                    }
                });
            });
            self.ui.help &= open;
        }
        if matches!(self.front.source, Source::Live { .. }) {
            ui.ctx().request_repaint_after(Duration::from_millis(33));
        }
    }

    fn controls(&mut self, ui: &mut Ui) {
        let Some(view) = self.view().cloned() else {
            ui.label("starting the session…");
            return;
        };
        ui.horizontal_wrapped(|ui| {
            ui.heading("pourlab");
            ui.label(RichText::new(&view.setup.name).strong());
            let phase = crate::front::phase_text(&view.phase);
            let colour =
                if matches!(view.phase, Phase::Faulted { .. }) { Color32::RED } else { ui.visuals().text_color() };
            ui.label(RichText::new(phase).color(colour).strong());
            if ui.small_button("? keys").on_hover_text("keyboard shortcuts (press ?)").clicked() {
                self.ui.help = !self.ui.help;
            }
        });
        let p = &view.progress;
        ui.horizontal_wrapped(|ui| {
            ui.label(self.front.progress_text(p, &view.counts));
            ui.add(egui::ProgressBar::new(p.trials_done as f32 / p.trials_total.max(1) as f32).desired_width(140.0));
        });
        ui.horizontal_wrapped(|ui| match &mut self.front.source {
            Source::Live { .. } => {
                for a in [Action::Start, Action::Pause, Action::Resume] {
                    if ui.add_enabled(view.actions.contains(&a), egui::Button::new(a.label())).clicked() {
                        self.front.act(a);
                    }
                }
                if ui.add_enabled(view.actions.contains(&Action::Resume), egui::Button::new("step one trial")).clicked()
                {
                    self.front.step_trial();
                }
                for a in [Action::Stop, Action::Abort] {
                    if ui.add_enabled(view.actions.contains(&a), egui::Button::new(a.label())).clicked() {
                        self.front.act(a);
                    }
                }
                if ui.button("save now").clicked() {
                    self.front.control(Control::SaveNow);
                    self.front.message = Some("saved".into());
                }
                ui.separator();
                let mut i = self.front.speed;
                egui::ComboBox::from_label("pace").selected_text(speed_label(SPEEDS[i])).show_ui(ui, |ui| {
                    for (k, s) in SPEEDS.iter().enumerate() {
                        ui.selectable_value(&mut i, k, speed_label(*s));
                    }
                });
                if i != self.front.speed {
                    self.front.set_speed(i);
                }
                self.exports(ui);
            }
            Source::Replay(r) => {
                let len = r.timeline.len();
                let mut n = r.position();
                ui.label(format!("replay of {}", r.name));
                if ui.button(if r.playing { "pause" } else { "play" }).clicked() {
                    r.playing = !r.playing;
                }
                if ui.button("< step").clicked() {
                    n = n.saturating_sub(1);
                }
                if ui.button("step >").clicked() {
                    n += 1;
                }
                ui.add(egui::Slider::new(&mut n, 0..=len).text("trials shown"));
                ui.add(egui::Slider::new(&mut r.trials_per_s, 0.5..=20.0).logarithmic(true).text("trials/s"));
                if n != r.position() {
                    r.seek(n);
                }
                self.exports(ui);
            }
        });
        if let Some(m) = &self.front.message {
            ui.label(RichText::new(m).italics());
        }
        if let Source::Live { crashed: Some(c), .. } = &self.front.source {
            ui.label(RichText::new(c).color(Color32::RED).strong());
        }
    }

    fn exports(&mut self, ui: &mut Ui) {
        ui.separator();
        let csv = ui.button("export CSV").clicked();
        let png = ui.button("export cost PNG").clicked();
        if !(csv || png) {
            return;
        }
        // the saved file is read only when asked for (it can be megabytes)
        let (file, base) = match self.front.file() {
            Ok(Some(f)) => f,
            Ok(None) => {
                self.front.message = Some("nothing saved to export yet".into());
                return;
            }
            Err(e) => {
                self.front.message = Some(format!("export failed: the saved file cannot be read: {e}"));
                return;
            }
        };
        let (p, r) = if csv {
            let p = base.with_extension("trials.csv");
            let r = crate::files::export_csv(&file, &p);
            (p, r)
        } else {
            let p = base.with_extension("costs.png");
            let r = crate::files::export_png(&file, &p);
            (p, r)
        };
        self.front.message = Some(match r {
            Ok(()) => format!("wrote {}", p.display()),
            Err(e) => format!("export failed: {e:#}"),
        });
    }

    fn hardware_panel(&mut self, ui: &mut Ui) {
        // a replay has no devices: no e-stop, no answers, only what was recorded
        let replay = matches!(self.front.source, Source::Replay(_));
        if replay {
            ui.label(RichText::new("replay: no devices, nothing moves").strong());
        } else {
            // the e-stop is always one click away, never behind a dialog
            let estop = egui::Button::new(RichText::new("E-STOP").size(22.0).strong().color(Color32::WHITE))
                .fill(Color32::from_rgb(200, 20, 20))
                .min_size(egui::vec2(ui.available_width(), 44.0));
            if ui.add_enabled(self.front.allowed(Action::EStop), estop).clicked() {
                self.front.act(Action::EStop);
            }
            ui.small("software protective stop — the arm's hard-wired e-stop stays mandatory");
        }
        if let Some(snap) = self.front.snapshot() {
            ui.small(format!("devices: {}", snap.runner.devices));
            if !snap.runner.limits.is_empty() {
                ui.small(pourlab_hardware::config::limits_summary(&snap.runner.limits));
                egui::CollapsingHeader::new("safety limits, every layer").show(ui, |ui| {
                    egui::Grid::new("limits").striped(true).show(ui, |ui| {
                        for h in ["field", "session", "hardware", "bridge", "in force"] {
                            ui.strong(h);
                        }
                        ui.end_row();
                        for r in &snap.runner.limits {
                            ui.label(format!("{} ({})", r.name, r.unit));
                            ui.label(format!("{}", r.session));
                            ui.label(format!("{}", r.hardware));
                            ui.label(r.bridge.map_or("—".into(), |b| format!("{b}")));
                            ui.label(format!("{} ({})", r.effective, r.set_by));
                            ui.end_row();
                        }
                    });
                });
            }
        }
        let Some(view) = self.view().cloned() else { return };
        if replay {
            // the devices' live state is not recorded: the trial, its faults and its log are
            self.trial_panel(ui, &view);
            views::joint_bars(ui, &view);
            return;
        }
        let d = &view.devices;
        ui.heading("arm");
        ui.label(format!(
            "{} · {} · {}",
            d.arm.link_text(),
            if d.arm.ready { "ready" } else { "not ready" },
            if d.arm.estop { "E-STOP ACTIVE" } else { "no e-stop" }
        ));
        if let Some(k) = d.arm.held_fault {
            ui.colored_label(
                Color32::from_rgb(200, 20, 20),
                format!("the bridge holds a fault ({k}): nothing moves until its READY, or a reset"),
            );
        }
        ui.label(match d.arm.pose {
            Some(p) => format!("pose y {:+.3} m, z {:+.3} m, φ {:.2} rad", p.y_m, p.z_m, p.phi_rad),
            None => "pose: moving / unknown".into(),
        });
        if ui.add_enabled(view.actions.contains(&Action::ResetEStop), egui::Button::new("reset e-stop")).clicked() {
            self.front.act(Action::ResetEStop);
        }
        views::joint_bars(ui, &view);
        ui.heading("scale");
        ui.label(d.scale.link_text());
        match &d.scale.last {
            Some(r) => {
                let text = format!(
                    "measured: last reading {} ({}){}",
                    r.value_text(),
                    r.source.word(),
                    if r.flags.is_empty() { String::new() } else { format!(" — flagged: {}", Flag::words(&r.flags)) }
                );
                ui.label(RichText::new(text).color(if r.flags.is_empty() {
                    ui.visuals().text_color()
                } else {
                    Color32::RED
                }));
            }
            None => {
                ui.label("no reading yet");
            }
        }
        if let Some(t) = d.scale.tare_g {
            ui.label(format!("tare {t:.1} g"));
        }
        ui.heading("operator");
        match &view.prompt {
            Some(p) => {
                let text = match &p.kind {
                    PromptKind::PrepareTrial { trial } => {
                        format!("Trial {}: refill the bottle and empty the glass, then confirm.", trial + 1)
                    }
                    PromptKind::DecideReading { trial, grams, flags } => format!(
                        "Trial {}: reading {}{} — accept, reject, read again or enter the value.",
                        trial + 1,
                        grams.map(|g| format!("{g:.1} g")).unwrap_or("missing".into()),
                        Flag::suffix(flags)
                    ),
                    PromptKind::ConfirmReading { trial, grams, flags } => format!(
                        "Trial {}: the typed {grams:.1} g is flagged [{}]. Confirm it, or choose otherwise.",
                        trial + 1,
                        Flag::words(flags)
                    ),
                    PromptKind::Fault { kind, message, .. } => format!("FAULT {kind}: {message}"),
                };
                ui.label(RichText::new(text).strong());
            }
            None => {
                ui.label("nothing to decide");
            }
        }
        ui.horizontal_wrapped(|ui| {
            // only the answers the prompt in force allows, always in this order
            for a in [
                Action::BottleRefilled,
                Action::AcceptReading,
                Action::RejectReading,
                Action::RetryReading,
                Action::ConfirmReading,
                Action::SkipTrial,
                Action::RetryTrial,
                Action::RetrySave,
                Action::ContinueUnsaved,
            ] {
                if view.actions.contains(&a) && ui.button(a.label()).clicked() {
                    self.front.act(a);
                }
            }
        });
        if view.actions.contains(&Action::EnterReading) {
            ui.horizontal(|ui| {
                ui.add(egui::TextEdit::singleline(&mut self.front.manual).desired_width(80.0).hint_text("grams"));
                let valid = self.front.manual.trim().parse::<f64>().is_ok_and(|g| g.is_finite() && g >= 0.0);
                if ui.add_enabled(valid, egui::Button::new("enter reading")).clicked() {
                    self.front.act(Action::EnterReading);
                }
            });
        }
        self.trial_panel(ui, &view);
    }

    /// The trial's attempts, readings and faults (live and replay).
    fn trial_panel(&mut self, ui: &mut Ui, view: &SessionView) {
        let d = &view.devices;
        if let Some(t) = &view.trial {
            ui.heading(format!("trial {}", t.index + 1));
            let (tilt_fail, gate) = pourlab::session::record::attempt_counts(&t.attempts);
            ui.label(format!(
                "{} attempt(s): {tilt_fail} failed the tilt check, {gate} refused by the safety gate",
                t.attempts.len()
            ));
            if let Some(r) = t.attempts.iter().rev().find_map(|a| a.refused.as_ref()) {
                ui.small(r.to_string());
            }
            if let Some(a) = t.attempts.last() {
                ui.label(format!(
                    "tilt check: mean φ of the final part {:.3} rad ({} {:.3})",
                    a.tail_mean_rad,
                    if a.passed { "≥" } else { "<" },
                    view.setup.tilt_threshold_rad
                ));
            }
            ui.label(format!(
                "{} reading(s), {} decision(s), {} fault(s)",
                t.readings.len(),
                t.decisions.len(),
                t.faults.len()
            ));
            for line in t.fault_lines() {
                ui.label(RichText::new(line).color(Color32::RED));
            }
        }
        if let Phase::Faulted { kind, message } = &view.phase {
            ui.label(RichText::new(format!("fault in force: {kind} — {message}")).color(Color32::RED));
        }
        if d.save_failed {
            ui.label(RichText::new("the last save FAILED: no motion until a save succeeds").color(Color32::RED));
        }
        ui.heading("log");
        for l in view.log.iter().rev().take(14) {
            let c = if l.warn { Color32::from_rgb(200, 80, 0) } else { ui.visuals().weak_text_color() };
            ui.label(RichText::new(format!("{:7.1} s  {}", l.at_s, l.text)).small().color(c));
        }
    }

    fn central(&mut self, ui: &mut Ui) {
        let Some(view) = self.view().cloned() else {
            ui.spinner();
            return;
        };
        let h = ((ui.available_height() - 30.0) / 2.0).max(120.0);
        let compare = self.ui.compare.clone();
        let step = self.front.side_step(self.ui.anim_step);
        let mut slice = None;
        ui.columns(2, |cols| {
            let w = cols[0].available_width();
            cols[0].strong("cost per trial (spilled g; red: noise-free test trials; grey ×: gaps)");
            views::cost_plot(&mut cols[0], &view, compare.as_ref(), h - 24.0);
            cols[0].strong("value function V over the goal plane, grad V, goals tried");
            if let Some(f) = view.learner.field.as_ref()
                && let Some(phi) = f.slice_phi_rad
            {
                let mut s = phi;
                let r = view.setup.workspace.phi_rad;
                if cols[0].add(egui::Slider::new(&mut s, r.min..=r.max).text("φ slice [rad]")).changed() {
                    slice = Some(s);
                }
            }
            views::value_field_plot(&mut cols[0], &view, h - 64.0);
            views::field_colour_bar(&mut cols[0], &view);
            cols[1].strong("trajectory of the current trial against the initial and the best");
            views::trajectory_plots(&mut cols[1], &view, h - 24.0);
            cols[1].strong("side view of the pour (the pouring model along the trajectory)");
            views::side_view(&mut cols[1], &view, step, egui::vec2(w, h - 24.0));
        });
        if let Some(s) = slice {
            self.front.control(Control::FieldSlice(Some(s)));
        }
    }
}

impl eframe::App for GuiApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        self.frame(ui);
    }

    fn on_exit(&mut self, _gl: Option<&eframe::glow::Context>) {
        self.close();
        // the window is gone: say where the session is and how to continue it
        if let Some(text) = self.front.farewell() {
            println!("{text}");
        }
    }
}

/// Opens the GUI window (glow renderer) and runs it until closed.
pub fn run(app: GuiApp, title: &str) -> anyhow::Result<()> {
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size([1500.0, 960.0]).with_title(title),
        renderer: eframe::Renderer::Glow,
        ..Default::default()
    };
    eframe::run_native(title, options, Box::new(|_cc| Ok(Box::new(app))))
        .map_err(|e| anyhow::anyhow!("the GUI could not start: {e}"))
}

/// True when a display is available for the GUI.
pub fn display_available() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}
