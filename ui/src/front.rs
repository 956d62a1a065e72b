//! What both operator UIs share: where the view comes from (a live runner or a replay
//! timeline) and how an action becomes an operator event. The GUI and the TUI differ only
//! in how they draw a [`SessionView`] and read clicks or keys.

use std::path::PathBuf;
use std::sync::Arc;

use pourlab::kinematics::{ArmModel, JOINT_NAMES, JointPath};
use pourlab::session::fault::FaultKind;
use pourlab::session::file::SessionFile;
use pourlab::session::protocol::{Action, OperatorEvent, PromptKind};
use pourlab::session::record::TrialCounts;
use pourlab::session::replay::Timeline;
use pourlab::session::view::{CostPoint, Phase, SessionView};
use pourlab_hardware::runner::{Control, Pace, RunnerHandle, Snapshot};

/// Session seconds per wall second of the demo: a simulated trial takes about 10 s of
/// session time, so about two trials a second.
pub const DEMO_SPEED: f64 = 20.0;

/// Speeds the pace selector offers (session seconds per wall second; `None` = as fast as
/// possible). 0.1× is a tenth of the robot's real time.
pub const SPEEDS: [Option<f64>; 9] =
    [Some(0.1), Some(0.5), Some(1.0), Some(2.0), Some(5.0), Some(DEMO_SPEED), Some(50.0), Some(200.0), None];

/// One column of a trajectory against time: `(t, y)`, `(t, z)` or `(t, φ)` for `axis`
/// 1, 2, 3 — what both UIs' trajectory plots draw.
pub fn column(t: &pourlab::session::safety::Trajectory, axis: usize) -> impl Iterator<Item = (f64, f64)> + '_ {
    t.samples.iter().map(move |s| (s[0], s[axis]))
}

/// How the completed trials ended, in words: "10 accepted, 1 rejected" (the categories
/// that are not zero, accepted always). Interrupted attempts are not completed trials (they
/// are run again) and are not counted here.
pub fn outcome_text(c: &TrialCounts) -> String {
    let mut parts = vec![format!("{} accepted", c.accepted)];
    for (n, word) in [(c.rejected, "rejected"), (c.skipped, "skipped")] {
        if n > 0 {
            parts.push(format!("{n} {word}"));
        }
    }
    parts.join(", ")
}

/// Progress in words, the same in both UIs: "epoch 2/9 · trial 4/8 · done 11/72 (10
/// accepted, 1 rejected) · 5.7 trials/min · elapsed 0:01:59 · left 0:10:41".
pub fn progress_text(p: &pourlab::session::view::Progress, counts: &TrialCounts, clock: Clock) -> String {
    let outcomes = if p.trials_done > 0 { format!(" ({})", outcome_text(counts)) } else { String::new() };
    let finished = p.trials_total > 0 && p.trials_done >= p.trials_total;
    let left = |wall: Option<f64>| match (finished, p.eta_s) {
        (true, _) => String::new(),
        (false, Some(e)) => match wall {
            Some(s) => format!(" · left {} (≈ {} wall)", hms(e), hms(e / s)),
            None => format!(" · left {}", hms(e)),
        },
        (false, None) => " · left –".into(),
    };
    let times = match clock {
        Clock::Real => format!("elapsed {}{}", hms(p.elapsed_s), left(None)),
        Clock::Scaled(s) => {
            format!("session time {} (≈ {} wall at {s}×){}", hms(p.elapsed_s), hms(p.elapsed_s / s), left(Some(s)))
        }
        Clock::AsFastAsPossible => {
            format!("session time {} (simulated as fast as possible){}", hms(p.elapsed_s), left(None))
        }
        Clock::Recorded => format!("session time {} (recorded)", hms(p.elapsed_s)),
    };
    if finished {
        return format!(
            "finished: {} of {} in {}{outcomes} · {times}",
            p.trials_done,
            plural(p.trials_total, "trial"),
            plural(p.epochs, "epoch")
        );
    }
    format!(
        "epoch {}/{} · trial {}/{} · done {}/{}{outcomes} · {} trials/min · {times}",
        (p.epoch + 1).min(p.epochs),
        p.epochs,
        (p.trial_in_epoch + 1).min(p.trials_per_epoch),
        p.trials_per_epoch,
        p.trials_done,
        p.trials_total,
        p.trials_per_minute.map(|t| format!("{t:.1}")).unwrap_or("–".into()),
    )
}

/// Which clock a session's times are in, for [`progress_text`]: the session's own time is
/// the wall clock only at 1×.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// Real time (1×, or real devices).
    Real,
    /// Simulated devices at this many times real time.
    Scaled(f64),
    /// Simulated devices as fast as the computer goes.
    AsFastAsPossible,
    /// A saved session's recorded times.
    Recorded,
}

/// The operator's keys: one map for the GUI, the TUI and the prompts of `pourlab run` —
/// the key, the action it takes, and what it does. (The GUI has no line editor behind `m`:
/// its grams field is in the panel; at the terminal of `run` grams are typed directly.)
pub const ACTION_KEYS: [(char, Action, &str); 10] = [
    ('a', Action::AcceptReading, "accept the reading"),
    ('r', Action::RejectReading, "reject the reading (a gap)"),
    ('t', Action::RetryReading, "read the scale again"),
    ('m', Action::EnterReading, "enter a reading by hand"),
    ('c', Action::ConfirmReading, "confirm a flagged typed value (after a failed save: continue unsaved)"),
    ('b', Action::BottleRefilled, "bottle refilled, glass emptied"),
    ('y', Action::RetryTrial, "retry the trial after a fault (after a failed save: retry the save)"),
    ('k', Action::SkipTrial, "skip the trial"),
    ('x', Action::Stop, "stop the trial"),
    ('e', Action::EStop, "e-stop (never asks)"),
];

/// The action key `c` takes while `prompt` is in force (after a failed save `y` retries
/// the save and `c` continues unsaved), or `None` when `c` is no action key.
pub fn action_of_key(c: char, prompt: Option<&PromptKind>) -> Option<Action> {
    let save_failed = matches!(prompt, Some(PromptKind::Fault { kind: FaultKind::SaveFailed, .. }));
    match c.to_ascii_lowercase() {
        'y' if save_failed => Some(Action::RetrySave),
        'c' if save_failed => Some(Action::ContinueUnsaved),
        k => ACTION_KEYS.iter().find(|(key, _, _)| *key == k).map(|(_, a, _)| *a),
    }
}

/// The key of an action in [`ACTION_KEYS`].
pub fn key_of(action: Action) -> Option<char> {
    ACTION_KEYS.iter().find(|(_, a, _)| *a == action).map(|(k, _, _)| *k)
}

/// The phase in words, for the top bar of the GUI and the TUI.
pub fn phase_text(p: &Phase) -> String {
    match p {
        Phase::WaitingForRobot { why } => format!("waiting for the arm: {why}"),
        Phase::Faulted { kind, message } => format!("FAULT {kind}: {message}"),
        Phase::Reading { attempt } => format!("reading the scale (request {attempt})"),
        Phase::Replay { trials_done, of } => format!("replay: after {trials_done} of {of} trials"),
        other => other.title().to_string(),
    }
}

/// Runs of consecutive trials with a cost, as `[trial, g]` points: one line each in the
/// GUI and the TUI, so gaps stay gaps.
pub fn cost_runs(costs: &[CostPoint]) -> Vec<Vec<[f64; 2]>> {
    let mut runs = Vec::new();
    let mut run: Vec<[f64; 2]> = Vec::new();
    for c in costs {
        match c.cost_g {
            Some(g) => run.push([(c.trial + 1) as f64, g]),
            None if !run.is_empty() => runs.push(std::mem::take(&mut run)),
            None => {}
        }
    }
    if !run.is_empty() {
        runs.push(run);
    }
    runs
}

/// `1 trial`, `2 trials`.
pub fn plural(n: usize, word: &str) -> String {
    if n == 1 { format!("1 {word}") } else { format!("{n} {word}s") }
}

/// Seconds as `h:mm:ss`, truncated to whole seconds (negative as 0; hours not wrapped).
pub fn hms(s: f64) -> String {
    let s = s.max(0.0) as u64;
    format!("{}:{:02}:{:02}", s / 3600, s / 60 % 60, s % 60)
}

/// One joint of a trajectory's joint path against its limits, as every front end (the
/// hardware panels, `check-trajectory`) shows it.
#[derive(Debug, Clone, PartialEq)]
pub struct JointRow {
    /// The joint's label from [`JOINT_NAMES`] (`S1` … `W2`).
    pub name: &'static str,
    /// Its lower limit (°).
    pub min_deg: f64,
    /// Its upper limit (°).
    pub max_deg: f64,
    /// The lowest angle over the path (°).
    pub low_deg: f64,
    /// The highest angle over the path (°).
    pub high_deg: f64,
    /// Its smallest distance from a limit over the path (°).
    pub margin_deg: f64,
    /// Peak speed over the path and its limit (°/s).
    pub speed_deg_s: (f64, f64),
    /// Peak acceleration over the path and its limit (°/s²).
    pub accel_deg_s2: (f64, f64),
    /// The joint closest to a limit.
    pub worst: bool,
}

/// The seven rows of a joint path.
pub fn joint_rows(arm: &ArmModel, path: &JointPath) -> Vec<JointRow> {
    arm.joints
        .iter()
        .zip(JOINT_NAMES)
        .enumerate()
        .map(|(j, (l, name))| JointRow {
            name,
            min_deg: l.min_deg,
            max_deg: l.max_deg,
            low_deg: path.low_deg[j],
            high_deg: path.high_deg[j],
            margin_deg: path.margin_deg[j],
            speed_deg_s: (path.peak_speed_deg_s[j], l.max_speed_deg_s),
            accel_deg_s2: (path.peak_accel_deg_s2[j], l.max_accel_deg_s2),
            worst: path.worst.0 == j,
        })
        .collect()
}

/// One line: the joint closest to a limit and where, and the lowest manipulability.
pub fn joint_summary(arm: &ArmModel, path: &JointPath) -> String {
    let (j, i) = path.worst;
    format!(
        "closest to a limit: {} at sample {i} ({:.1}° from it; margin {}°), lowest manipulability {:.3} at sample {} \
         (floor {})",
        JOINT_NAMES.get(j).copied().unwrap_or("?"),
        path.margin_deg.get(j).copied().unwrap_or(f64::NAN),
        arm.margin_deg,
        path.min_manipulability.0,
        path.min_manipulability.1,
        arm.min_manipulability
    )
}

/// The side view's window `([y0, y1], [z0, z1])` (m): the glass and the workspace, and, with
/// an arm model, the whole arm over the trial (every 10th sample), so that the figure does
/// not move while the trial plays.
pub fn side_window(view: &SessionView) -> ([f64; 2], [f64; 2]) {
    let g = &view.setup.geometry;
    let (mut y, mut z): ([f64; 2], [f64; 2]) = ([-0.5, 0.05], [g.glass_rim_z_m - g.glass_height_m - 0.02, 0.2]);
    if let (Some(arm), Some(path)) = (view.setup.arm.as_deref(), view.trial.as_ref().and_then(|t| t.joints.as_deref()))
    {
        for q in path.joints_rad.iter().step_by(10) {
            for p in arm.stick_yz(q) {
                y = [y[0].min(p[0] - 0.03), y[1].max(p[0] + 0.03)];
                z = [z[0].min(p[1] - 0.03), z[1].max(p[1] + 0.03)];
            }
        }
    }
    (y, z)
}

/// True for the phases of a trial before its pouring motion starts.
pub fn before_motion(p: &Phase) -> bool {
    matches!(
        p,
        Phase::Idle
            | Phase::Paused
            | Phase::WaitingForRobot { .. }
            | Phase::Returning { .. }
            | Phase::Preparing
            | Phase::Taring
            | Phase::Uploading
    )
}

/// The label of a speed.
pub fn speed_label(s: Option<f64>) -> String {
    match s {
        Some(s) if s == DEMO_SPEED => format!("{s}× (demo)"),
        Some(s) => format!("{s}×"),
        None => "as fast as possible".into(),
    }
}

/// A saved session played back trial by trial from its [`Timeline`].
pub struct Replay {
    /// The file, checked to replay; the view after any number of trials comes from it.
    pub timeline: Timeline,
    /// The file's path as given: shown in the title, and the base name of exports.
    pub name: String,
    n: usize,
    view: SessionView,
    /// True while playback advances by itself ([`Front::play`]); it stops after the last trial.
    pub playing: bool,
    /// Playback speed in trials per second of UI time (2 at first).
    pub trials_per_s: f64,
    /// When the last step was played (UI time, s).
    pub since_s: f64,
}

impl Replay {
    /// The replay of `file`, shown after all its trials.
    pub fn new(file: SessionFile, name: String) -> anyhow::Result<Self> {
        let timeline = Timeline::new(file).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        let n = timeline.len();
        let view = timeline.view(n).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        Ok(Self { timeline, name, n, view, playing: false, trials_per_s: 2.0, since_s: 0.0 })
    }

    /// Shows the session after `n` trials.
    pub fn seek(&mut self, n: usize) {
        let n = n.min(self.timeline.len());
        if let Ok(v) = self.timeline.view(n) {
            self.n = n;
            self.view = v;
        }
    }

    /// Number of trials the shown view is after (0 to `timeline.len()`).
    pub fn position(&self) -> usize {
        self.n
    }
}

/// Where the GUI's view comes from.
pub enum Source {
    /// A session running on the runner.
    Live {
        /// The runner; `None` once [`Front::close`] has shut it down.
        handle: Option<RunnerHandle>,
        /// The newest snapshot taken by [`Front::refresh`]; `None` before the first.
        latest: Option<Arc<Snapshot>>,
        /// Where the session is saved.
        out: Option<PathBuf>,
        /// The runner ended without finishing its last snapshot (a crash).
        crashed: Option<String>,
    },
    /// A saved session played back from its file.
    Replay(Box<Replay>),
}

/// A front end's state: the source of views and what was sent.
pub struct Front {
    /// Where the view comes from.
    pub source: Source,
    /// The pace selector's index into [`SPEEDS`].
    pub speed: usize,
    /// The value typed for a manual reading.
    pub manual: String,
    /// A message for the status line (exports, refusals).
    pub message: Option<String>,
    /// Every operator event sent, in order.
    pub sent: Vec<OperatorEvent>,
    /// Real devices: the session runs in real time and the pace cannot be changed.
    pub pace_locked: bool,
    /// The device flags that continue this session (`--sim`, or the real devices' URLs).
    pub resume_flags: String,
    /// A closed live session's final state and number of trials.
    pub ended: Option<(pourlab::session::machine::State, usize)>,
}

impl Front {
    /// A front end for a session running on `handle`, saved to `out`.
    pub fn live(handle: RunnerHandle, out: Option<PathBuf>, speed: Option<f64>) -> Self {
        let speed = SPEEDS.iter().position(|s| *s == speed).unwrap_or(5);
        Self {
            source: Source::Live { handle: Some(handle), latest: None, out, crashed: None },
            speed,
            manual: String::new(),
            message: None,
            sent: Vec::new(),
            pace_locked: false,
            resume_flags: "--sim".into(),
            ended: None,
        }
    }

    /// A front end replaying `replay`.
    pub fn replay(replay: Replay) -> Self {
        Self {
            source: Source::Replay(Box::new(replay)),
            speed: 5,
            manual: String::new(),
            message: None,
            sent: Vec::new(),
            pace_locked: false,
            resume_flags: String::new(),
            ended: None,
        }
    }

    /// The command that continues this live session, if it is saved to a file.
    pub fn resume_command(&self) -> Option<String> {
        match &self.source {
            Source::Live { out: Some(out), .. } => Some(
                crate::command(&format!("run --resume {} {}", out.display(), self.resume_flags)).trim_end().to_string(),
            ),
            _ => None,
        }
    }

    /// What to print once the front end has closed: where the session is saved, how far
    /// it got, and, unless it finished, the command that continues it.
    pub fn farewell(&self) -> Option<String> {
        let Source::Live { out: Some(out), latest, .. } = &self.source else { return None };
        let (state, trials) = match (self.ended, latest) {
            (Some(ended), _) => ended,
            (None, Some(s)) => (s.view.state, s.view.costs.len()),
            (None, None) => return Some(format!("session file: {}", out.display())),
        };
        let mut text = format!("session {state:?} after {trials} trial(s), saved to {}", out.display());
        if state != pourlab::session::machine::State::Finished
            && let Some(cmd) = self.resume_command()
        {
            text.push_str(&format!("\ncontinue it: {cmd}"));
        }
        Some(text)
    }

    /// The view drawn now.
    pub fn view(&self) -> Option<&SessionView> {
        match &self.source {
            Source::Live { latest, .. } => latest.as_ref().map(|s| &s.view),
            Source::Replay(r) => Some(&r.view),
        }
    }

    /// The latest snapshot (live).
    pub fn snapshot(&self) -> Option<&Arc<Snapshot>> {
        match &self.source {
            Source::Live { latest, .. } => latest.as_ref(),
            Source::Replay(_) => None,
        }
    }

    /// The live session's runner; `None` in replay or once closed.
    pub fn handle(&self) -> Option<&RunnerHandle> {
        match &self.source {
            Source::Live { handle, .. } => handle.as_ref(),
            Source::Replay(_) => None,
        }
    }

    /// Takes the newest snapshot from the runner (never blocks). Returns whether it is new.
    pub fn refresh(&mut self) -> bool {
        let Source::Live { handle, latest, crashed, out } = &mut self.source else { return false };
        let Some(h) = handle.as_ref() else { return false };
        let mut new = false;
        if let Some(s) = h.latest() {
            new = latest.as_ref().is_none_or(|l| l.revision != s.revision);
            *latest = Some(s);
        }
        if h.is_done() && !latest.as_ref().is_some_and(|s| s.runner.done) && crashed.is_none() {
            *crashed = Some(format!(
                "the session's worker stopped unexpectedly; the last autosave is kept in {}",
                out.as_ref().map(|p| p.display().to_string()).unwrap_or("memory".into())
            ));
        }
        new
    }

    /// True when the view lists `a`.
    pub fn allowed(&self, a: Action) -> bool {
        self.view().is_some_and(|v| v.actions.contains(&a))
    }

    /// Sends the event of `action` (answers to the prompt in force) if the view allows it.
    pub fn act(&mut self, action: Action) {
        if !self.allowed(action) {
            self.message = Some(format!("{} is not possible now", action.label()));
            return;
        }
        let prompt = self.view().and_then(|v| v.prompt.as_ref().map(|p| p.id));
        let grams = self.manual.trim().parse::<f64>().unwrap_or(f64::NAN);
        let ev = action.event(prompt, grams);
        self.send(ev);
        if action == Action::EnterReading {
            self.manual.clear();
        }
    }

    /// Sends an operator event.
    pub fn send(&mut self, ev: OperatorEvent) {
        if let Some(h) = self.handle() {
            h.send(ev.clone());
        }
        self.sent.push(ev);
    }

    /// Sends a control to the runner.
    pub fn control(&self, c: Control) {
        if let Some(h) = self.handle() {
            h.control(c);
        }
    }

    /// Pause between trials, run one trial, pause again.
    pub fn step_trial(&mut self) {
        if self.allowed(Action::Resume) {
            self.send(OperatorEvent::Resume);
            self.send(OperatorEvent::Pause);
        }
    }

    /// Space: pause or resume (or start); in replay, play or pause.
    pub fn toggle_pause(&mut self) {
        if let Source::Replay(r) = &mut self.source {
            r.playing = !r.playing;
            return;
        }
        for a in [Action::Pause, Action::Resume, Action::Start] {
            if self.allowed(a) {
                self.act(a);
                return;
            }
        }
    }

    /// The clock the view's times are in.
    pub fn clock(&self) -> Clock {
        match &self.source {
            Source::Replay(_) => Clock::Recorded,
            Source::Live { .. } => match SPEEDS.get(self.speed).copied().flatten() {
                Some(1.0) => Clock::Real,
                Some(s) => Clock::Scaled(s),
                None => Clock::AsFastAsPossible,
            },
        }
    }

    /// The progress line with its times in the right clock.
    pub fn progress_text(&self, p: &pourlab::session::view::Progress, counts: &TrialCounts) -> String {
        progress_text(p, counts, self.clock())
    }

    /// Chooses entry `i` of [`SPEEDS`].
    pub fn set_speed(&mut self, i: usize) {
        if self.pace_locked {
            self.message = Some("real devices run in real time: the pace is fixed at 1×".into());
            return;
        }
        self.speed = i.min(SPEEDS.len() - 1);
        let pace = match SPEEDS[self.speed] {
            Some(s) => Pace::RealTime { speed: s },
            None => Pace::AsFastAsPossible,
        };
        self.control(Control::SetPace(pace));
    }

    /// Replay: shows the session after `n` trials (clamped); `None` when live.
    pub fn seek(&mut self, n: impl FnOnce(usize, usize) -> usize) {
        if let Source::Replay(r) = &mut self.source {
            let to = n(r.position(), r.timeline.len());
            r.seek(to);
        }
    }

    /// Advances a playing replay at its speed (`now_s`: the UI's clock). Returns whether it
    /// is playing.
    pub fn play(&mut self, now_s: f64) -> bool {
        let Source::Replay(r) = &mut self.source else { return false };
        if r.playing && now_s - r.since_s >= 1.0 / r.trials_per_s {
            r.since_s = now_s;
            let n = r.position() + 1;
            if n > r.timeline.len() {
                r.playing = false;
            } else {
                r.seek(n);
            }
        }
        r.playing
    }

    /// The step of the shown trial the pour side view draws: along the running motion
    /// live (the start before it moves, the end after), `anim_step` cycling in replay;
    /// `None` = the last step.
    pub fn side_step(&self, anim_step: usize) -> Option<usize> {
        let view = self.view()?;
        let t = view.trial.as_ref()?;
        let p = t.pour.as_ref()?;
        match self.source {
            Source::Replay(_) => Some(anim_step % p.bottle.len().max(1)),
            Source::Live { .. } => match t.motion_t_s {
                Some(ts) => Some(p.step_at(ts)),
                None if t.in_flight && before_motion(&view.phase) => Some(0),
                None => None,
            },
        }
    }

    /// The saved file the exports read, and the base name for their outputs: `Ok(None)`
    /// when nothing is saved, an error (with its cause) when the saved file cannot be read.
    pub fn file(&self) -> Result<Option<(SessionFile, PathBuf)>, String> {
        match &self.source {
            Source::Replay(r) => Ok(Some((r.timeline.file().clone(), PathBuf::from(&r.name)))),
            Source::Live { out: Some(out), .. } => match crate::files::read_session(out) {
                Ok(f) => Ok(Some((f, out.clone()))),
                Err(_) if !out.exists() => Ok(None),
                Err(e) => Err(format!("{e:#}")),
            },
            Source::Live { .. } => Ok(None),
        }
    }

    /// Ends the session's run: a running session is aborted (motion stopped, file saved,
    /// resumable).
    pub fn close(&mut self) {
        if let Source::Live { handle, .. } = &mut self.source
            && let Some(h) = handle.take()
            && let Ok(session) = h.shutdown()
        {
            self.ended = Some((session.state(), session.trials().len()));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_outcomes_name_every_kind_that_happened_and_accepted_always() {
        let none = TrialCounts::default();
        assert_eq!(outcome_text(&none), "0 accepted");
        let c = TrialCounts { accepted: 10, rejected: 1, skipped: 0, interrupted: 2, readings: 14, faults: 1 };
        assert_eq!(outcome_text(&c), "10 accepted, 1 rejected", "interrupted attempts are not done trials");
        let skipped = TrialCounts { skipped: 3, ..c };
        assert_eq!(outcome_text(&skipped), "10 accepted, 1 rejected, 3 skipped");
    }
}
