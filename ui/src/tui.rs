//! The operator app in a terminal (ratatui with crossterm through ratatui's re-export), for a
//! session supervised over SSH. It draws the same [`SessionView`] as the GUI and talks to
//! the same runner through the shared [`Front`]: the two never disagree about a number.
//!
//! `TuiApp::draw` is a pure function of the view and the app's small state, so tests render
//! it into a `TestBackend`; `TuiApp::on_key` takes key events without a terminal. ratatui
//! diffs frames and sends only changed cells, which keeps a slow SSH link usable.

use std::time::{Duration, Instant};

use ratatui::Frame;
use ratatui::crossterm::event::{self, Event as TermEvent, KeyCode, KeyEvent, KeyEventKind, KeyModifiers};
use ratatui::layout::{Constraint, Layout, Rect};
use ratatui::style::{Color, Modifier, Style};
use ratatui::symbols::Marker;
use ratatui::text::{Line, Span};
use ratatui::widgets::canvas::{Canvas, Line as CLine, Points};
use ratatui::widgets::{Axis, Block, Borders, Chart, Clear, Dataset, GraphType, Paragraph, Wrap};

use crate::front::{Front, SPEEDS, Source, speed_label};
use crate::front::{cost_runs, phase_text};
use pourlab::session::protocol::{Action, Flag, PromptKind};
use pourlab::session::view::{Phase, SessionView};
use pourlab_hardware::runner::Control;

/// Key bindings as the help overlay and the footer show them: key, what it does, and the
/// action it needs (shown only when allowed). The action keys are
/// [`crate::front::ACTION_KEYS`]' (a test holds the two together).
pub const KEYS: [(&str, &str, Option<Action>); 17] = [
    ("?", "help", None),
    ("q", "quit (asks when a session is running; saves)", None),
    ("space", "pause / resume (replay: play / pause)", None),
    ("n", "step one trial (when paused)", Some(Action::Resume)),
    ("a", "accept the reading", Some(Action::AcceptReading)),
    ("r", "reject the reading (a gap)", Some(Action::RejectReading)),
    ("t", "read the scale again", Some(Action::RetryReading)),
    ("m", "enter a reading by hand", Some(Action::EnterReading)),
    ("c", "confirm a flagged typed value", Some(Action::ConfirmReading)),
    ("b", "bottle refilled, glass emptied", Some(Action::BottleRefilled)),
    ("y", "retry the trial after a fault", Some(Action::RetryTrial)),
    ("k", "skip the trial", Some(Action::SkipTrial)),
    ("x", "stop the trial", Some(Action::Stop)),
    ("e", "e-stop (never asks)", Some(Action::EStop)),
    ("s", "save now", None),
    ("+ / -", "faster / slower", None),
    ("← → Home End", "replay timeline", None),
];

/// The ratatui operator UI over a [`Front`], drawn in a loop by [`run`] until `quit` is set.
pub struct TuiApp {
    /// The view source and the actions (shared with the GUI).
    pub front: Front,
    /// The help overlay is open.
    pub help: bool,
    /// The line editor of a manual reading, while open.
    pub editing: Option<String>,
    /// Asking whether to quit a running session.
    pub confirm_quit: bool,
    /// The app should end.
    pub quit: bool,
    /// Animation step of the side view in replay.
    pub anim_step: usize,
    /// The UI's clock (s) for replay playback.
    pub clock_s: f64,
}

impl TuiApp {
    /// A terminal app on `front`.
    pub fn new(front: Front) -> Self {
        Self { front, help: false, editing: None, confirm_quit: false, quit: false, anim_step: 0, clock_s: 0.0 }
    }

    fn running(&self) -> bool {
        matches!(self.front.source, Source::Live { .. }) && self.front.view().is_some_and(|v| !v.state.is_terminal())
    }

    /// Handles one key event (press events only; repeats and releases are ignored).
    pub fn on_key(&mut self, key: KeyEvent) {
        if key.kind != KeyEventKind::Press {
            return;
        }
        if key.modifiers.contains(KeyModifiers::CONTROL) && key.code == KeyCode::Char('c') {
            self.front.close();
            self.quit = true;
            return;
        }
        if let Some(text) = &mut self.editing {
            match key.code {
                KeyCode::Char(c) if c.is_ascii_digit() || c == '.' => text.push(c),
                KeyCode::Backspace => {
                    text.pop();
                }
                KeyCode::Enter => {
                    self.front.manual = text.clone();
                    self.editing = None;
                    self.front.act(Action::EnterReading);
                }
                KeyCode::Esc => self.editing = None,
                _ => {}
            }
            return;
        }
        if self.confirm_quit {
            match key.code {
                KeyCode::Char('y') => {
                    self.front.close();
                    self.quit = true;
                }
                _ => self.confirm_quit = false,
            }
            return;
        }
        match key.code {
            KeyCode::Char('?') => self.help = !self.help,
            KeyCode::Esc => self.help = false,
            KeyCode::Char('q') if self.running() => self.confirm_quit = true,
            KeyCode::Char('q') => {
                self.front.close();
                self.quit = true;
            }
            KeyCode::Char(' ') => self.front.toggle_pause(),
            KeyCode::Char('n') => self.front.step_trial(),
            KeyCode::Char('m') if self.front.allowed(Action::EnterReading) => self.editing = Some(String::new()),
            KeyCode::Char('s') => {
                self.front.control(Control::SaveNow);
                self.front.message = Some("saved".into());
            }
            KeyCode::Char('+') => self.front.set_speed(self.front.speed + 1),
            KeyCode::Char('-') => self.front.set_speed(self.front.speed.saturating_sub(1)),
            KeyCode::Left => self.front.seek(|n, _| n.saturating_sub(1)),
            KeyCode::Right => self.front.seek(|n, _| n + 1),
            KeyCode::Home => self.front.seek(|_, _| 0),
            KeyCode::End => self.front.seek(|_, len| len),
            KeyCode::Char(c) => {
                let prompt = self.front.view().and_then(|v| v.prompt.as_ref().map(|p| p.kind.clone()));
                if let Some(a) = crate::front::action_of_key(c, prompt.as_ref()) {
                    self.front.act(a);
                }
            }
            _ => {}
        }
    }

    /// Draws the whole screen.
    pub fn draw(&self, f: &mut Frame) {
        let area = f.area();
        let Some(view) = self.front.view() else {
            f.render_widget(Paragraph::new("starting the session…"), area);
            return;
        };
        let rows = Layout::vertical([Constraint::Length(2), Constraint::Min(8), Constraint::Length(1)]).split(area);
        f.render_widget(header(view, self), rows[0]);
        let cols = Layout::horizontal([Constraint::Percentage(62), Constraint::Percentage(38)]).split(rows[1]);
        let left =
            Layout::vertical([Constraint::Percentage(40), Constraint::Percentage(28), Constraint::Percentage(32)])
                .split(cols[0]);
        cost_chart(f, view, left[0]);
        let traj = Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).split(left[1]);
        trajectory_charts(f, view, traj[0], traj[1]);
        let low = Layout::horizontal([Constraint::Percentage(50), Constraint::Percentage(50)]).split(left[2]);
        value_field(f, view, low[0]);
        side_view(f, view, self.front.side_step(self.anim_step), low[1]);
        let right = Layout::vertical([Constraint::Percentage(62), Constraint::Percentage(38)]).split(cols[1]);
        f.render_widget(hardware_panel(view, self), right[0]);
        f.render_widget(log_pane(view, right[1].height), right[1]);
        f.render_widget(footer(view), rows[2]);
        if self.help {
            popup(f, area, 64, KEYS.len() as u16 + 2, help_text(), " keys ");
        }
        if let Some(t) = &self.editing {
            let text =
                vec![Line::from(format!("grams in the glass: {t}_")), Line::from("Enter = use it, Esc = cancel")];
            popup(f, area, 40, 4, text, " manual reading ");
        }
        if self.confirm_quit {
            let resume = self.front.resume_command().unwrap_or_else(|| "pourlab run --resume FILE".into());
            let text = vec![
                Line::from("The session is running."),
                Line::from("Quit? It is aborted (motion stopped) and saved; this continues it:"),
                Line::from(resume),
                Line::from("y = quit, any key = stay"),
            ];
            popup(f, area, 76, 6, text, " quit ");
        }
    }

    /// Advances the clock: refreshes the view and plays a replay.
    pub fn tick(&mut self, dt_s: f64) {
        self.clock_s += dt_s;
        self.front.refresh();
        self.front.play(self.clock_s);
        self.anim_step = self.anim_step.wrapping_add(3);
    }
}

fn popup(f: &mut Frame, area: Rect, w: u16, h: u16, text: Vec<Line<'static>>, title: &'static str) {
    let w = w.min(area.width);
    let h = h.min(area.height);
    let r = Rect { x: area.x + (area.width - w) / 2, y: area.y + (area.height - h) / 2, width: w, height: h };
    f.render_widget(Clear, r);
    f.render_widget(Paragraph::new(text).block(Block::default().borders(Borders::ALL).title(title)), r);
}

fn help_text() -> Vec<Line<'static>> {
    KEYS.iter()
        .map(|(k, what, _)| Line::from(vec![Span::styled(format!("{k:>13}  "), Style::new().bold()), Span::raw(*what)]))
        .collect()
}

fn header<'a>(view: &'a SessionView, app: &TuiApp) -> Paragraph<'a> {
    let phase_style = if matches!(view.phase, Phase::Faulted { .. }) {
        Style::new().fg(Color::Red).add_modifier(Modifier::BOLD)
    } else {
        Style::new().add_modifier(Modifier::BOLD)
    };
    let pace = match &app.front.source {
        Source::Live { .. } => speed_label(SPEEDS[app.front.speed.min(SPEEDS.len() - 1)]),
        Source::Replay(r) => {
            format!("replay {:.1} trials/s{}", r.trials_per_s, if r.playing { ", playing" } else { "" })
        }
    };
    let l1 = Line::from(vec![
        Span::styled("pourlab ", Style::new().fg(Color::Cyan).bold()),
        Span::raw(format!("{} · ", view.setup.name)),
        Span::styled(phase_text(&view.phase), phase_style),
        Span::raw(format!(" · {pace}")),
    ]);
    let l2 = Line::from(format!(
        "{}{}",
        app.front.progress_text(&view.progress, &view.counts),
        app.front.message.as_ref().map(|m| format!(" · {m}")).unwrap_or_default()
    ));
    Paragraph::new(vec![l1, l2])
}

fn bounds(points: impl Iterator<Item = f64>, pad: f64) -> [f64; 2] {
    let (lo, hi) = points.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    if !lo.is_finite() || !hi.is_finite() {
        return [0.0, 1.0];
    }
    let w = (hi - lo).max(1e-9);
    [lo - w * pad, hi + w * pad]
}

fn labels(b: [f64; 2], digits: usize) -> Vec<Span<'static>> {
    vec![Span::raw(format!("{:.*}", digits, b[0])), Span::raw(format!("{:.*}", digits, b[1]))]
}

fn cost_chart(f: &mut Frame, view: &SessionView, area: Rect) {
    let runs: Vec<Vec<(f64, f64)>> =
        cost_runs(&view.costs).into_iter().map(|r| r.into_iter().map(|p| (p[0], p[1])).collect()).collect();
    let tests: Vec<(f64, f64)> =
        view.costs.iter().filter(|c| c.test).filter_map(|c| c.cost_g.map(|g| ((c.trial + 1) as f64, g))).collect();
    let gaps: Vec<(f64, f64)> =
        view.costs.iter().filter(|c| c.cost_g.is_none()).map(|c| ((c.trial + 1) as f64, 0.0)).collect();
    let xb = [0.0, (view.costs.len().max(8) + 1) as f64];
    let yb = bounds(view.costs.iter().filter_map(|c| c.cost_g).chain([0.0]), 0.05);
    let epochs: Vec<Vec<(f64, f64)>> =
        view.epoch_tests.iter().map(|e| vec![(e.trial as f64 + 1.5, yb[0]), (e.trial as f64 + 1.5, yb[1])]).collect();
    let mut ds: Vec<Dataset> = epochs
        .iter()
        .map(|e| {
            Dataset::default()
                .marker(Marker::Braille)
                .graph_type(GraphType::Line)
                .style(Style::new().fg(Color::DarkGray))
                .data(e)
        })
        .collect();
    for (i, r) in runs.iter().enumerate() {
        let d = Dataset::default().marker(Marker::Braille).style(Style::new().fg(Color::Blue)).data(r);
        let d = if r.len() > 1 { d.graph_type(GraphType::Line) } else { d.graph_type(GraphType::Scatter) };
        ds.push(if i == 0 { d.name("exploration") } else { d });
    }
    ds.push(
        Dataset::default()
            .name("test")
            .marker(Marker::Dot)
            .graph_type(GraphType::Scatter)
            .style(Style::new().fg(Color::Red))
            .data(&tests),
    );
    if !gaps.is_empty() {
        ds.push(
            Dataset::default()
                .name("gap")
                .marker(Marker::Dot)
                .graph_type(GraphType::Scatter)
                .style(Style::new().fg(Color::DarkGray))
                .data(&gaps),
        );
    }
    let faults = view.fault_marks();
    if !faults.is_empty() {
        ds.push(
            // unnamed: the title says what yellow is, and the legend keeps its room
            Dataset::default()
                .marker(Marker::Block)
                .graph_type(GraphType::Scatter)
                .style(Style::new().fg(Color::Yellow))
                .data(&faults),
        );
    }
    let refused = view.refused_reading_marks();
    if !refused.is_empty() {
        ds.push(
            Dataset::default()
                .marker(Marker::Dot)
                .graph_type(GraphType::Scatter)
                .style(Style::new().fg(Color::Magenta))
                .data(&refused),
        );
    }
    let mut title = match gaps.len() {
        0 => " spilled per trial [g] · red: test".to_string(),
        n => format!(" spilled per trial [g] · red: test · grey: {n} gap{}", if n == 1 { "" } else { "s" }),
    };
    if !faults.is_empty() {
        title.push_str(&format!(" · yellow: {} with faults", faults.len()));
    }
    if !refused.is_empty() {
        title.push_str(&format!(" · magenta: {} with refused readings", refused.len()));
    }
    title.push(' ');
    let chart = Chart::new(ds)
        .block(Block::default().borders(Borders::ALL).title(title))
        .x_axis(Axis::default().bounds(xb).labels(labels(xb, 0)))
        .y_axis(Axis::default().bounds(yb).labels(labels(yb, 0)));
    f.render_widget(chart, area);
}

fn trajectory_charts(f: &mut Frame, view: &SessionView, yz: Rect, phi: Rect) {
    let cur = view.trial.as_ref().and_then(|t| t.trajectory.clone());
    let col = |t: &pourlab::session::safety::Trajectory, i: usize| -> Vec<(f64, f64)> {
        crate::front::column(t, i).collect()
    };
    let d = cur.as_ref().map(|t| t.duration_s()).unwrap_or(5.0).max(0.1);
    let xb = [0.0, d];
    let (y, z, p) = match &cur {
        Some(t) => (col(t, 1), col(t, 2), col(t, 3)),
        None => (vec![], vec![], vec![]),
    };
    let best_phi = view.best.as_ref().map(|b| col(&b.trajectory, 3)).unwrap_or_default();
    let init_phi = view.initial.as_ref().map(|b| col(&b.trajectory, 3)).unwrap_or_default();
    let yzb = bounds(y.iter().chain(&z).map(|p| p.1), 0.05);
    let c1 = Chart::new(vec![
        Dataset::default()
            .name("y")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::Blue))
            .data(&y),
        Dataset::default()
            .name("z")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::Magenta))
            .data(&z),
    ])
    .block(Block::default().borders(Borders::ALL).title(" y, z [m] "))
    .x_axis(Axis::default().bounds(xb).labels(labels(xb, 0)))
    .y_axis(Axis::default().bounds(yzb).labels(labels(yzb, 2)));
    f.render_widget(c1, yz);
    let thr = view.setup.tilt_threshold_rad;
    let tail = vec![(d * (1.0 - view.setup.tilt_tail_fraction), thr), (d, thr)];
    let lim = vec![(0.0, view.setup.phi_limit_rad.max), (d, view.setup.phi_limit_rad.max)];
    let pb = [0.0, view.setup.phi_limit_rad.max * 1.05];
    let c2 = Chart::new(vec![
        Dataset::default()
            .name("5π/8")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::Yellow))
            .data(&tail),
        Dataset::default()
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::Red))
            .data(&lim),
        Dataset::default()
            .name("initial")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::DarkGray))
            .data(&init_phi),
        Dataset::default()
            .name("best")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::Green))
            .data(&best_phi),
        Dataset::default()
            .name("φ")
            .marker(Marker::Braille)
            .graph_type(GraphType::Line)
            .style(Style::new().fg(Color::Blue))
            .data(&p),
    ])
    .block(Block::default().borders(Borders::ALL).title(" φ [rad] vs best "))
    .x_axis(Axis::default().bounds(xb).labels(labels(xb, 0)))
    .y_axis(Axis::default().bounds(pb).labels(labels(pb, 1)));
    f.render_widget(c2, phi);
}

/// A colour ramp from a dark grey-blue (0: unexplored, not the terminal's background) to
/// a bright blue (1), the GUI's heat map in terminal colours.
fn ramp(u: f64) -> Color {
    let u = u.clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * u).round() as u8;
    Color::Rgb(lerp(55.0, 60.0), lerp(62.0, 150.0), lerp(75.0, 240.0))
}

fn value_field(f: &mut Frame, view: &SessionView, area: Rect) {
    let block = Block::default().borders(Borders::ALL).title(" V and grad V over the goal plane ");
    let Some(field) = view.learner.field.clone() else {
        f.render_widget(Paragraph::new("goals are not learned (shape only)").block(block), area);
        return;
    };
    let nx = field.xs.len();
    let xb = [field.xs[0] - field.cell[0] / 2.0, field.xs[nx - 1] + field.cell[0] / 2.0];
    let yb = [field.ys[0] - field.cell[1] / 2.0, field.ys[field.ys.len() - 1] + field.cell[1] / 2.0];
    let span = (field.v_max - field.v_min).max(1e-12);
    let goals: Vec<(f64, f64)> = view.goals.iter().map(|g| (g.goal[0], g.goal[1])).collect();
    let current = view.learner.current_goal.clone();
    // every half-block of the canvas is painted with its nearest cell, so the map is solid
    let (px, py) = (area.width.saturating_sub(2).max(1) as usize, 2 * area.height.saturating_sub(2).max(1) as usize);
    let ny = field.ys.len();
    let canvas = Canvas::default().block(block).marker(Marker::HalfBlock).x_bounds(xb).y_bounds(yb).paint(move |ctx| {
        for r in 0..py {
            let y = yb[0] + (yb[1] - yb[0]) * (r as f64 + 0.5) / py as f64;
            let j = (((y - yb[0]) / (yb[1] - yb[0])) * ny as f64).floor().clamp(0.0, (ny - 1) as f64) as usize;
            for c in 0..px {
                let x = xb[0] + (xb[1] - xb[0]) * (c as f64 + 0.5) / px as f64;
                let i = (((x - xb[0]) / (xb[1] - xb[0])) * nx as f64).floor().clamp(0.0, (nx - 1) as f64) as usize;
                let u = (field.value(i, j) - field.v_min) / span;
                ctx.draw(&Points { coords: &[(x, y)], color: ramp(u) });
            }
        }
        ctx.layer();
        // sparse arrows (every other one each way), a shaft and two head strokes
        let per_row = (field.arrows.len() as f64).sqrt().round().max(1.0) as usize;
        for (k, (o, t)) in field.arrows.iter().enumerate() {
            if (k % per_row) % 2 == 1 || (k / per_row) % 2 == 1 {
                continue;
            }
            let (dx, dy) = (t[0] - o[0], t[1] - o[1]);
            if dx.hypot(dy) < 1e-12 {
                continue;
            }
            let c = Color::White;
            ctx.draw(&CLine { x1: o[0], y1: o[1], x2: t[0], y2: t[1], color: c });
            for s in [0.5f64, -0.5] {
                let (cs, sn) = (s.cos(), s.sin());
                let (hx, hy) = (-(dx * cs - dy * sn) * 0.3, -(dx * sn + dy * cs) * 0.3);
                ctx.draw(&CLine { x1: t[0], y1: t[1], x2: t[0] + hx, y2: t[1] + hy, color: c });
            }
        }
        for w in goals.windows(2) {
            ctx.draw(&CLine { x1: w[0].0, y1: w[0].1, x2: w[1].0, y2: w[1].1, color: Color::Rgb(230, 140, 30) });
        }
        if let Some(c) = current.as_ref().filter(|c| c.len() >= 2) {
            ctx.draw(&Points { coords: &[(c[0], c[1])], color: Color::Red });
        }
    });
    f.render_widget(canvas, area);
}

fn side_view(f: &mut Frame, view: &SessionView, step: Option<usize>, area: Rect) {
    let g = view.setup.geometry.clone();
    let block = Block::default().borders(Borders::ALL).title(" pour (model) ");
    let Some(t) = view.trial.clone() else {
        f.render_widget(Paragraph::new("no trial yet").block(block), area);
        return;
    };
    let fill_g = view.setup.fill_g;
    let arm = view.setup.arm.clone();
    let window = crate::front::side_window(view);
    let canvas = Canvas::default().block(block).marker(Marker::Braille).x_bounds(window.0).y_bounds(window.1).paint(
        move |ctx| {
            let (gy, r, rim) = (g.glass_center_y_m, g.glass_radius_m, g.glass_rim_z_m);
            let bottom = rim - g.glass_height_m;
            let wall = Color::Gray;
            for (x1, y1, x2, y2) in
                [(gy - r, rim, gy - r, bottom), (gy + r, rim, gy + r, bottom), (gy - r, bottom, gy + r, bottom)]
            {
                ctx.draw(&CLine { x1, y1, x2, y2, color: wall });
            }
            let (Some(traj), Some(pour)) = (t.trajectory.as_ref(), t.pour.as_ref()) else { return };
            let k = step.unwrap_or(pour.bottle.len().saturating_sub(1)).min(pour.bottle.len().saturating_sub(1));
            let (in_glass, spilled, bottle) = (pour.in_glass[k], pour.spilled[k], pour.bottle[k]);
            let level = (in_glass * g.fill_volume_m3 / (std::f64::consts::PI * r * r)).min(g.glass_height_m);
            let mut z = bottom;
            while z < bottom + level {
                ctx.draw(&CLine { x1: gy - r, y1: z, x2: gy + r, y2: z, color: Color::LightBlue });
                z += 0.004;
            }
            let Some(s) = traj.samples.get(k) else { return };
            let (y, zz, phi) = (s[1], s[2], s[3]);
            let axis = (g.pour_direction * phi.sin(), phi.cos());
            let n = (-axis.1, axis.0);
            let (len, half) = (0.14, g.bottle_radius_m);
            let e = (y - axis.0 * len, zz - axis.1 * len);
            let c = [
                (y + n.0 * half * 0.45, zz + n.1 * half * 0.45),
                (e.0 + n.0 * half, e.1 + n.1 * half),
                (e.0 - n.0 * half, e.1 - n.1 * half),
                (y - n.0 * half * 0.45, zz - n.1 * half * 0.45),
            ];
            for i in 0..4 {
                let (a, b) = (c[i], c[(i + 1) % 4]);
                ctx.draw(&CLine { x1: a.0, y1: a.1, x2: b.0, y2: b.1, color: Color::White });
            }
            if let (Some(arm), Some(path)) = (arm.as_deref(), t.joints.as_deref())
                && let Some(q) = path.joints_rad.get(k.min(path.joints_rad.len().saturating_sub(1)))
            {
                let pts = arm.stick_yz(q);
                for w in pts.windows(2) {
                    ctx.draw(&CLine { x1: w[0][0], y1: w[0][1], x2: w[1][0], y2: w[1][1], color: Color::DarkGray });
                }
            }
            let stream = g.stream_points(y, zz, bottle * g.fill_volume_m3, phi, 16);
            let land = stream.last().map(|p| p.0).unwrap_or(y);
            let colour = if g.lands_in_glass(land) { Color::Blue } else { Color::Red };
            for w in stream.windows(2) {
                ctx.draw(&CLine { x1: w[0].0, y1: w[0].1, x2: w[1].0, y2: w[1].1, color: colour });
            }
            ctx.print(
                window.0[0] + 0.01,
                window.1[1] - 0.03,
                format!("model: trial {} in {:.0} g spilt {:.0} g", t.index + 1, in_glass * fill_g, spilled * fill_g),
            );
        },
    );
    f.render_widget(canvas, area);
}

fn hardware_panel<'a>(view: &'a SessionView, app: &TuiApp) -> Paragraph<'a> {
    let d = &view.devices;
    let red = Style::new().fg(Color::Red).add_modifier(Modifier::BOLD);
    if let Phase::Replay { trials_done, of } = &view.phase {
        let mut lines = vec![Line::from(format!("replay: after {trials_done} of {of} trials (no devices)"))];
        if let Some(t) = &view.trial {
            lines.push(Line::from(format!(
                "trial {}: {}, {} reading(s), {} fault(s)",
                t.index + 1,
                t.status.word(),
                t.readings.len(),
                t.faults.len()
            )));
            if let Some(c) = t.cost_g {
                lines.push(Line::from(format!("measured: spilled {c:.1} g")));
            }
            let red = Style::new().fg(Color::Red);
            lines.extend(t.fault_lines().into_iter().map(|l| Line::styled(l, red)));
        }
        lines.extend(joint_lines(view));
        return Paragraph::new(lines)
            .wrap(Wrap { trim: true })
            .block(Block::default().borders(Borders::ALL).title(" hardware "));
    }
    let mut lines = Vec::new();
    if app.front.pace_locked
        && let Some(snap) = app.front.snapshot()
    {
        // real devices: the links themselves (endpoints, connected or not, timeouts)
        lines.push(Line::from(format!("devices: {}", snap.runner.devices)));
        lines.push(Line::from(pourlab_hardware::config::limits_summary(&snap.runner.limits)));
    }
    lines.extend([
        Line::from(format!(
            "arm {} · {}{}{}",
            d.arm.link_text(),
            if d.arm.ready { "ready" } else { "not ready" },
            if d.arm.estop { " · E-STOP" } else { "" },
            d.arm.held_fault.map(|k| format!(" · HOLDS A FAULT ({k}): waits for READY or a reset")).unwrap_or_default()
        )),
        Line::from(match d.arm.pose {
            Some(p) => format!("pose y {:+.3} z {:+.3} φ {:.2}", p.y_m, p.z_m, p.phi_rad),
            None => "pose: moving / unknown".into(),
        }),
        Line::from(format!("scale {}", d.scale.link_text())),
    ]);
    if let Some(r) = &d.scale.last {
        let text = format!("last {}{}", r.value_text(), Flag::suffix(&r.flags));
        lines.push(Line::styled(text, if r.flags.is_empty() { Style::new() } else { red }));
    }
    if let Some(t) = &view.trial {
        let (tilt, gate) = pourlab::session::record::attempt_counts(&t.attempts);
        lines.push(Line::from(format!(
            "trial {}: {} attempts ({tilt} tilt, {gate} gate)",
            t.index + 1,
            t.attempts.len()
        )));
    }
    lines.extend(joint_lines(view));
    match &view.prompt {
        Some(p) => {
            let text = match &p.kind {
                PromptKind::PrepareTrial { trial } => {
                    format!("PROMPT trial {}: refill bottle, empty glass (b)", trial + 1)
                }
                PromptKind::DecideReading { grams, flags, .. } => format!(
                    "PROMPT reading {}{} (a/r/t/m)",
                    grams.map(|g| format!("{g:.1} g")).unwrap_or("missing".into()),
                    Flag::suffix(flags)
                ),
                PromptKind::ConfirmReading { grams, .. } => format!("PROMPT typed {grams:.1} g is flagged (c/r/t/m)"),
                PromptKind::Fault { kind, .. } => format!("PROMPT fault {kind} (y/k)"),
            };
            lines.push(Line::styled(text, Style::new().fg(Color::Yellow).add_modifier(Modifier::BOLD)));
        }
        None => lines.push(Line::from("no prompt")),
    }
    if let Phase::Faulted { kind, message } = &view.phase {
        lines.push(Line::styled(format!("FAULT {kind}: {message}"), red));
    }
    if d.save_failed {
        lines.push(Line::styled("LAST SAVE FAILED: no motion", red));
    }
    if let Source::Live { crashed: Some(c), .. } = &app.front.source {
        lines.push(Line::styled(c.clone(), red));
    }
    Paragraph::new(lines).wrap(Wrap { trim: true }).block(Block::default().borders(Borders::ALL).title(" hardware "))
}

/// The trial's joint path against the limits (with an arm model in the gate): one line per
/// joint, `S2 ▕··▓▓▓·······▏ 49…60° 30° to spare`, the sweep's cells between the limits
/// (the margin's cells `░`), the joint closest to a limit in red, then the summary.
fn joint_lines(view: &SessionView) -> Vec<Line<'static>> {
    let (Some(arm), Some(path)) = (view.setup.arm.as_deref(), view.trial.as_ref().and_then(|t| t.joints.as_deref()))
    else {
        return Vec::new();
    };
    const CELLS: usize = 16;
    let mut out = vec![Line::from("joints (this trial's trajectory):")];
    for r in crate::front::joint_rows(arm, path) {
        let cell = |deg: f64| (((deg - r.min_deg) / (r.max_deg - r.min_deg)) * CELLS as f64).floor() as isize;
        let (a, b) = (cell(r.low_deg), cell(r.high_deg));
        let (m0, m1) = (cell(r.min_deg + arm.margin_deg), cell(r.max_deg - arm.margin_deg));
        let bar: String = (0..CELLS as isize)
            .map(|c| {
                if c >= a && c <= b {
                    '▓'
                } else if c < m0 || c > m1 {
                    '░'
                } else {
                    '·'
                }
            })
            .collect();
        let text = format!("{} ▕{bar}▏ {:.0}…{:.0}° {:.0}° to spare", r.name, r.low_deg, r.high_deg, r.margin_deg);
        out.push(if r.worst { Line::styled(text, Style::new().fg(Color::Red)) } else { Line::from(text) });
    }
    out.push(Line::from(crate::front::joint_summary(arm, path)));
    out
}

fn log_pane(view: &SessionView, height: u16) -> Paragraph<'_> {
    let n = height.saturating_sub(2) as usize;
    let lines: Vec<Line> = view
        .log
        .iter()
        .rev()
        .take(n)
        .rev()
        .map(|l| {
            let s = if l.warn { Style::new().fg(Color::Yellow) } else { Style::new().fg(Color::Gray) };
            Line::styled(format!("{:6.0}s {}", l.at_s, l.text), s)
        })
        .collect();
    Paragraph::new(lines).block(Block::default().borders(Borders::ALL).title(" log "))
}

fn footer(view: &SessionView) -> Paragraph<'_> {
    let mut spans = vec![
        Span::styled("? ", Style::new().bold()),
        Span::raw("help  "),
        Span::styled("q ", Style::new().bold()),
        Span::raw("quit  "),
    ];
    let replay = matches!(view.phase, Phase::Replay { .. });
    for (k, what, a) in KEYS.iter().skip(2) {
        let shown = match (a, *k) {
            (Some(a), _) => view.actions.contains(a),
            // saving and the pace belong to a live session, the timeline to a replay
            (None, "s" | "+ / -") => !replay,
            (None, k) if k.starts_with('←') => replay,
            _ => true,
        };
        if shown {
            spans.push(Span::styled(format!("{k} "), Style::new().bold()));
            spans.push(Span::raw(format!("{}  ", what.split(" (").next().unwrap_or(what))));
        }
    }
    Paragraph::new(Line::from(spans))
}

/// Runs the app in the terminal until it quits: restores the terminal on exit and on panic
/// (ratatui's `init`), draws at up to 20 frames per second, handles resize by drawing again.
pub fn run(mut app: TuiApp) -> anyhow::Result<()> {
    let mut terminal = ratatui::init();
    let r = (|| -> anyhow::Result<()> {
        let frame = Duration::from_millis(50);
        let mut last = Instant::now();
        while !app.quit {
            app.tick(last.elapsed().as_secs_f64());
            last = Instant::now();
            terminal.draw(|f| app.draw(f))?;
            if event::poll(frame)? {
                match event::read()? {
                    TermEvent::Key(k) => app.on_key(k),
                    TermEvent::Resize(_, _) => {}
                    _ => {}
                }
            }
        }
        Ok(())
    })();
    ratatui::restore();
    // the screen is gone: say where the session is and how to continue it
    app.front.close();
    if let Some(text) = app.front.farewell() {
        println!("{text}");
    }
    r
}
