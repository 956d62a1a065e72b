//! `pourlab run`, `pourlab run --resume`, `pourlab check-session` and the default demo:
//! front ends of the wall-clock runner (`pourlab_hardware::runner`) in a plain terminal.
//! The session runs on the runner's worker thread and saves after every trial; this
//! module only prints what the session's view says and turns typed answers into
//! operator events that name their prompt.

use std::io::{BufRead, IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::fault::FaultKind;
use pourlab::session::machine::{Session, State};
use pourlab::session::protocol::{Action, Answer, OperatorEvent, Prompt, PromptKind};
use pourlab::session::record::{SessionTrial, TrialStatus};
use pourlab::session::sim::SimDevices;
use pourlab_hardware::config::HardwareConfig;
use pourlab_hardware::devices::{Devices, HardwareDevices};
use pourlab_hardware::runner::{self, Control, Pace, RunnerHandle, RunnerOptions, Snapshot};
use pourlab_hardware::simulators::{Lab, LabOptions};
use pourlab_hardware::storage::{FileStorage, Storage};

use crate::files::{export_csv, export_png, read_config, read_hardware, read_session};

use crate::front::plural;

/// One line describing a finished trial.
pub fn trial_line(t: &SessionTrial) -> String {
    let stage = t.stage.map(|s| s.kind()).unwrap_or("?");
    let what = match t.status {
        TrialStatus::Accepted => {
            format!("{:6.1} g in glass, cost {:6.1} g", t.accepted_g.unwrap_or(f64::NAN), t.cost_g.unwrap_or(f64::NAN))
        }
        TrialStatus::Rejected => "reading rejected (gap)".to_string(),
        TrialStatus::Skipped => "skipped".to_string(),
        TrialStatus::InFlight => "interrupted".to_string(),
    };
    let mut notes = Vec::new();
    if t.readings.len() > 1 {
        notes.push(format!("{} readings", t.readings.len()));
    }
    let (_, refused) = pourlab::session::record::attempt_counts(&t.tilt_attempts);
    if t.tilt_attempts.len() > 1 {
        notes.push(format!("{} ({refused} refused by the gate)", plural(t.tilt_attempts.len(), "attempt")));
    }
    if !t.faults.is_empty() {
        let kinds: Vec<String> = t.faults.iter().map(|f| f.kind.to_string()).collect();
        notes.push(format!("{}: {}", plural(t.faults.len(), "fault"), kinds.join(", ")));
    }
    notes.extend(t.learner_notes.iter().cloned());
    let notes = if notes.is_empty() { String::new() } else { format!("  [{}]", notes.join(", ")) };
    format!("trial {:3} (epoch {}, {stage:7}): {what}{notes}", t.index + 1, t.epoch + 1)
}

/// The question for a prompt, with the keys that answer it.
fn question(p: &Prompt) -> String {
    let flags = pourlab::session::record::Flag::suffix;
    match &p.kind {
        PromptKind::PrepareTrial { trial } => {
            format!("trial {}: refill the bottle, empty the glass, press Enter (k = skip, q = abort) ", trial + 1)
        }
        PromptKind::DecideReading { trial, grams, flags: f } => format!(
            "trial {}: reading {}{} — a = accept, r = reject, t = read again, k = skip, or type grams: ",
            trial + 1,
            grams.map(|g| format!("{g:.1} g")).unwrap_or("missing".into()),
            flags(f)
        ),
        PromptKind::ConfirmReading { trial, grams, flags: f } => format!(
            "trial {}: typed {grams:.1} g is flagged{} — c = confirm, r = reject, t = read again, or type grams: ",
            trial + 1,
            flags(f)
        ),
        PromptKind::Fault { kind: FaultKind::SaveFailed, message, .. } => {
            format!("SAVE FAILED: {message} — y = retry the save, c = continue unsaved, q = abort: ")
        }
        PromptKind::Fault { kind, message, .. } => {
            format!("FAULT {kind}: {message} — y = retry the trial, k = skip it, q = abort: ")
        }
    }
}

/// The operator event a typed line means for prompt `p`, or `None` when the line is no
/// answer to it (it is asked again: nothing runs on a value the operator did not mean).
fn answer_of(p: &Prompt, line: &str) -> Option<OperatorEvent> {
    let a = line.trim();
    if a == "q" {
        return Some(OperatorEvent::Abort);
    }
    if a.is_empty() && matches!(p.kind, PromptKind::PrepareTrial { .. }) {
        return Some(p.answer(Answer::BottleRefilled));
    }
    // one key: the keymap every front end shares (whether the session takes the action
    // now, the caller checks against the view's actions)
    let mut chars = a.chars();
    if let (Some(c), None) = (chars.next(), chars.next())
        && let Some(action) = crate::front::action_of_key(c, Some(&p.kind))
    {
        // grams are typed directly here, not behind `m`
        return (action != Action::EnterReading).then(|| action.event(Some(p.id), f64::NAN));
    }
    match &p.kind {
        PromptKind::DecideReading { .. } | PromptKind::ConfirmReading { .. } => {
            Some(p.answer(Answer::EnterReading { grams: a.parse::<f64>().ok().filter(|x| x.is_finite())? }))
        }
        _ => None,
    }
}

/// Options of `pourlab run`.
pub struct RunOptions {
    /// Session configuration (new sessions).
    pub config: Option<PathBuf>,
    /// Session file to continue.
    pub resume: Option<PathBuf>,
    /// Where to save (default: the resumed file).
    pub out: Option<PathBuf>,
    /// Which devices the session runs on: `--sim`, or the scale and robot URLs ([`open_devices`]).
    pub devices: DeviceArgs,
    /// Accept valid readings without asking; flagged ones are retried, then rejected.
    pub auto_accept: bool,
    /// Override the number of epochs.
    pub epochs: Option<usize>,
    /// Session seconds per wall second (0: as fast as possible; default 0 with
    /// --auto-accept, 1 otherwise).
    pub speed: Option<f64>,
    /// Overwrite `out` if it exists.
    pub force: bool,
    /// Print one line per trial.
    pub verbose: bool,
}

/// `pourlab run`: a new session (`--config`) or a resumed one, run to its end and saved; an
/// error when it had to stop for a person or was interrupted ([`Interrupted`]).
pub fn run(opts: RunOptions) -> Result<()> {
    let (session, out) = match (&opts.resume, &opts.config) {
        (Some(file), _) => {
            let f = read_session(file)?;
            if !f.status.is_resumable() {
                bail!(
                    "{}: the session is finished ({} trials); nothing to resume",
                    file.display(),
                    f.record.trials.len()
                );
            }
            let mut s = f.restore().map_err(|e| anyhow!("{}: {e}", file.display()))?;
            if opts.auto_accept || opts.epochs.is_some() {
                // the policy and length are part of the file; flags may change them
                let mut cfg = s.config().clone();
                if opts.auto_accept {
                    cfg.policy = Policy::headless();
                }
                if let Some(e) = opts.epochs {
                    cfg.schedule.epochs = e;
                }
                s = Session::restore(cfg, f.record.clone()).map_err(|e| anyhow!("{}: {e}", file.display()))?;
            }
            println!("resuming {} after {} trials", file.display(), s.trials().len());
            (s, opts.out.clone().unwrap_or_else(|| file.clone()))
        }
        (None, Some(cfg_path)) => {
            let mut cfg = read_config(cfg_path)?;
            if let Some(e) = opts.epochs {
                cfg.schedule.epochs = e;
            }
            if opts.auto_accept {
                cfg.policy = Policy::headless();
            } else {
                cfg.policy.on_flagged = FlaggedPolicy::Ask;
            }
            let out = opts.out.clone().ok_or_else(|| anyhow!("--out FILE.ron is required for a new session"))?;
            if !opts.force {
                refuse_existing(&out)?;
            }
            (Session::new(cfg).map_err(|e| anyhow!("{}: {e}", cfg_path.display()))?, out)
        }
        (None, None) => bail!("give --config FILE for a new session or --resume FILE.ron"),
    };
    let headless = session.config().policy.auto_accept;
    let pace = match opts.speed {
        Some(s) if s > 0.0 => Pace::RealTime { speed: s },
        Some(_) if !opts.devices.sim => bail!("--speed 0 (as fast as possible) needs the simulated devices (--sim)"),
        Some(_) => Pace::AsFastAsPossible,
        None if headless && opts.devices.sim => Pace::AsFastAsPossible,
        None => Pace::REAL,
    };
    let speed = match pace {
        Pace::RealTime { speed } => speed,
        Pace::AsFastAsPossible => 1.0,
    };
    let (devices, device_flags) = open_devices(&opts.devices, session.config(), speed)?;
    let storage: Box<dyn Storage> = Box::new(FileStorage::new(&out));
    let handle = runner::spawn(session, devices, storage, RunnerOptions { pace, start: true })
        .context("starting the session's worker thread")?;
    let speed_flag = opts.speed.map(|s| format!(" --speed {s}")).unwrap_or_default();
    let resume_hint = format!(
        "{} run --resume {} {device_flags}{speed_flag}{}",
        crate::invocation(),
        out.display(),
        if headless { " --auto-accept" } else { "" }
    );
    // Ctrl-C and SIGTERM on a headless run are an operator abort: the runner stops the
    // motion, records the interrupted attempt and saves; then the resume hint, exit 130
    let interrupted = Arc::new(AtomicBool::new(false));
    if headless {
        let (flag, controls) = (interrupted.clone(), handle.sender());
        if let Err(e) = ctrlc::set_handler(move || {
            flag.store(true, Ordering::SeqCst);
            let _ = controls.send(Control::Shutdown);
        }) {
            eprintln!("note: Ctrl-C cannot be caught ({e}): it would kill the run without saving");
        }
    }
    let (session, stop) = drive(handle, headless, opts.verbose)?;
    let s = &session;
    match s.state() {
        State::Finished => println!(
            "finished: {}, {}, digest {:016x}, saved to {}",
            plural(s.trials().len(), "trial"),
            plural(s.snapshots().len(), "epoch"),
            s.digest(),
            out.display()
        ),
        _ if s.save_failed() => println!(
            "aborted after {} trials (digest {:016x}); the last save to {} failed",
            s.trials().len(),
            s.digest(),
            out.display()
        ),
        _ => println!(
            "aborted after {} trials (digest {:016x}), saved to {} — resume with `{resume_hint}`",
            s.trials().len(),
            s.digest(),
            out.display()
        ),
    }
    // a Ctrl-C that came after the session finished interrupted nothing
    if interrupted.load(Ordering::SeqCst) && s.state() != State::Finished {
        return Err(Interrupted.into());
    }
    if let Some(why) = stop {
        bail!("{why}");
    }
    Ok(())
}

/// A headless run stopped by Ctrl-C or SIGTERM (the session was aborted and saved): the
/// binary exits with 130, as a shell does for an interrupted command.
#[derive(Debug)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("interrupted: the motion was stopped and the session saved")
    }
}

impl std::error::Error for Interrupted {}

/// Which devices a session runs on (the flags of `run`, `gui` and `tui`).
#[derive(Debug, Clone, Default)]
pub struct DeviceArgs {
    /// `--sim`: the in-process simulated devices; the URLs and the hardware config are ignored.
    pub sim: bool,
    /// `--scale`: `tcp://HOST:PORT` or `serial:///dev/ttyX?baud=9600`; `None` falls back to the
    /// session config's `hardware.scale`.
    pub scale: Option<String>,
    /// `--robot`: the bridge's `tcp://HOST:PORT`; `None` falls back to `hardware.robot`.
    pub robot: Option<String>,
    /// `--hardware`: a hardware config file (limits, driver settings); `None` uses the defaults.
    pub hardware: Option<PathBuf>,
}

impl DeviceArgs {
    /// True when the session runs on the real drivers (a URL given by a flag or by the
    /// session config's `hardware` section, for either device) rather than the in-process
    /// simulators. With one device named and not the other, opening them then fails, naming
    /// what is missing: a session meant for the robot never falls back to a simulator.
    pub fn real(&self, cfg: &SessionConfig) -> bool {
        let (scale, robot) = self.endpoints(cfg);
        !self.sim && (scale.is_some() || robot.is_some())
    }

    /// The scale's and the bridge's URLs: a flag's, else the session config's `hardware`.
    fn endpoints(&self, cfg: &SessionConfig) -> (Option<String>, Option<String>) {
        (
            self.scale.clone().or_else(|| cfg.hardware.scale.clone()),
            self.robot.clone().or_else(|| cfg.hardware.robot.clone()),
        )
    }
}

/// The devices of a session: the in-process simulators with `--sim`, else the MT-SICS
/// scale and the bridge at the URLs of the flags (or of the session config's `hardware`
/// section), with the hardware config's limits. Also the flags that name them again (for
/// the resume hint).
///
/// `speed` is the session's pace (session seconds per wall second): the bridge must run at
/// the same time scale (a real one at 1, a simulator at its `--time-scale`), or the client
/// refuses it at connect, naming both numbers.
pub fn open_devices(args: &DeviceArgs, cfg: &SessionConfig, speed: f64) -> Result<(Box<dyn Devices>, String)> {
    if args.sim {
        return Ok((Box::new(SimDevices::new(cfg)), "--sim".into()));
    }
    let (scale, robot) = match args.endpoints(cfg) {
        (Some(scale), Some(robot)) => (scale, robot),
        (None, None) => bail!(
            "no devices: give --sim for the simulated ones, or --scale URL and --robot URL (or `hardware: (scale: Some(\"…\"), robot: Some(\"…\"))` in the session config); `pourlab sim-hardware` starts simulators that speak the real protocols"
        ),
        (None, Some(robot)) => bail!(
            "the robot is named ({robot}) but no scale: give --scale URL (or `hardware: (scale: Some(\"…\"))` in the session config); a session on the real arm does not fall back to a simulated scale"
        ),
        (Some(scale), None) => bail!(
            "the scale is named ({scale}) but no robot: give --robot URL (or `hardware: (robot: Some(\"…\"))` in the session config); a session on the real scale does not fall back to a simulated arm"
        ),
    };
    let hw = match &args.hardware {
        Some(p) => read_hardware(p)?,
        None => HardwareConfig::default(),
    };
    let hw_flag = args.hardware.as_ref().map(|p| format!(" --hardware {}", p.display())).unwrap_or_default();
    // refused before anything connects: limits the client would refuse, or deadlines that
    // race the scale driver's
    hw.agree_with(cfg)?;
    let devices = HardwareDevices::new(&scale, &robot, hw)?
        .expecting_time_scale(speed)
        .expecting_session_limits(cfg.safety.clone());
    Ok((Box::new(devices), format!("--scale {scale} --robot {robot}{hw_flag}")))
}

/// Refuses to start a new session over an existing file: an unfinished session there is
/// pointed to `--resume`, anything else to `--force`.
fn refuse_existing(out: &Path) -> Result<()> {
    if !out.exists() {
        return Ok(());
    }
    let p = out.display();
    match read_session(out) {
        Ok(f) if f.status.is_resumable() => bail!(
            "{p} exists and holds an unfinished session ({} trials): continue it with `{} run --resume {p} --sim` \
             (or your --scale/--robot), or pass --force to overwrite it",
            f.record.trials.len(),
            crate::invocation()
        ),
        Ok(f) => bail!(
            "{p} exists and holds a finished session ({} trials); choose another --out, or pass --force to overwrite it",
            f.record.trials.len()
        ),
        Err(_) => bail!("{p} exists; choose another --out, or pass --force to overwrite it"),
    }
}

/// Calls `on` with every snapshot the runner publishes (the newest when several came at
/// once) until the runner is done; the last snapshot is always seen.
fn follow(handle: &RunnerHandle, mut on: impl FnMut(&Snapshot)) {
    let mut revision = 0;
    loop {
        let Some(snap) = handle.wait_newer(revision, Duration::from_millis(200)) else {
            if handle.is_done() {
                return;
            }
            continue;
        };
        revision = snap.revision;
        on(&snap);
        if snap.runner.done {
            return;
        }
    }
}

/// Prints what the runner's snapshots say, answers prompts (from the terminal, or — in a
/// headless run — by aborting when a person is needed), until the runner ends. Returns the
/// session and, if the run had to stop for a person, why.
///
/// The terminal is read on its own thread, so a line typed while the arm moves is acted on
/// at once: `q` aborts (the motion stops, the attempt is recorded, the file saved) without
/// waiting for the next question. While the arm moves, one line shows how far it is.
fn drive(handle: RunnerHandle, headless: bool, verbose: bool) -> Result<(Session, Option<String>)> {
    let mut printed: Option<usize> = None;
    let mut asked = None;
    let mut stop = None;
    let lines = if headless { None } else { Some(stdin_lines()) };
    let mut prompt: Option<Prompt> = None;
    let mut answered = None;
    let interactive = std::io::stdin().is_terminal();
    let mut actions: Vec<pourlab::session::protocol::Action> = Vec::new();
    let mut pending: std::collections::VecDeque<Option<String>> = std::collections::VecDeque::new();
    let mut aborting = false;
    let mut moving_shown = false;
    let mut revision = 0;
    loop {
        let snap = handle.wait_newer(revision, Duration::from_millis(50));
        if let Some(snap) = &snap {
            revision = snap.revision;
            if moving_shown && !matches!(snap.view.phase, pourlab::session::view::Phase::Moving { .. }) {
                println!();
                moving_shown = false;
            }
            print_progress(snap, &mut printed, verbose);
            if snap.runner.done {
                break;
            }
            if let pourlab::session::view::Phase::Moving { since_s, duration_s } = snap.view.phase
                && verbose
                && !headless
            {
                let t = (snap.view.now_s - since_s).clamp(0.0, duration_s);
                print!(
                    "\r  trial {}: moving {t:4.1} / {duration_s:.1} s (q + Enter aborts)",
                    snap.view.progress.trials_done + 1
                );
                let _ = std::io::stdout().flush();
                moving_shown = true;
            }
            actions.clone_from(&snap.view.actions);
            // a prompt already answered stays in the view until the runner took the answer
            prompt = snap.view.prompt.clone().filter(|p| Some(p.id) != answered);
            if let Some(p) = &prompt
                && asked != Some(p.id)
            {
                asked = Some(p.id);
                if headless {
                    let why = match &p.kind {
                        PromptKind::Fault { kind: FaultKind::SaveFailed, message, .. } => format!(
                            "{message}: stopped before the next motion ({} trials done)",
                            snap.view.progress.trials_done
                        ),
                        PromptKind::Fault { kind, message, .. } => {
                            format!("{kind}: {message} — a person has to decide")
                        }
                        _ => {
                            format!("the session asks \"{}\", and a headless run cannot answer", question(p).trim_end())
                        }
                    };
                    stop = Some(why);
                    // abort (saving if it can) and end, even if that save fails too
                    handle.control(Control::Shutdown);
                } else {
                    // at a terminal, a line typed before this question was shown must not
                    // start motion (an extra Enter, a `y` meant for an earlier fault): the
                    // questions that lead to motion take only lines typed after them.
                    // Piped input (a script) is taken in order.
                    if interactive && matches!(p.kind, PromptKind::PrepareTrial { .. } | PromptKind::Fault { .. }) {
                        pending.extend(lines.iter().flat_map(|l| l.try_iter()));
                        let eof = pending.iter().any(Option::is_none);
                        pending.clear();
                        if eof {
                            pending.push_back(None);
                        }
                    }
                    print!("{}", question(p));
                    let _ = std::io::stdout().flush();
                }
            }
        } else if handle.is_done() {
            break;
        }
        let Some(lines) = &lines else { continue };
        // lines typed ahead wait for their question; `q` acts at once, also mid-motion
        pending.extend(lines.try_iter());
        if prompt.is_none()
            && !aborting
            && let Some(k) = pending.iter().position(|l| l.as_deref().is_some_and(|l| l.trim() == "q"))
        {
            pending.drain(..=k);
            println!("\naborting: the motion stops and the session is saved (the file resumes)");
            aborting = true;
            handle.send(OperatorEvent::Abort);
            continue;
        }
        while let Some(p) = prompt.clone() {
            let Some(line) = pending.pop_front() else { break };
            let ev = match line {
                None if aborting => {
                    // the abort's save failed and nobody can answer: end the run (it saves
                    // if it can)
                    handle.control(Control::Shutdown);
                    break;
                }
                None => {
                    println!("\nend of input: aborting (the file resumes)");
                    pending.push_front(None);
                    OperatorEvent::Abort
                }
                Some(l) => match answer_of(&p, &l) {
                    // an answer the session does not take now (a retry during an e-stop)
                    Some(ev) if !actions.contains(&ev.action()) => {
                        let now: Vec<&str> = actions.iter().map(|a| a.label()).collect();
                        println!("`{}` is not possible now (possible: {})", l.trim(), now.join(", "));
                        print!("{}", question(&p));
                        let _ = std::io::stdout().flush();
                        continue;
                    }
                    Some(ev) => ev,
                    None => {
                        println!("`{}` is not an answer here (see `pourlab run --help`)", l.trim());
                        print!("{}", question(&p));
                        let _ = std::io::stdout().flush();
                        continue;
                    }
                },
            };
            aborting |= matches!(ev, OperatorEvent::Abort);
            // an answer closes its prompt: the next line waits for the next question
            answered = Some(p.id);
            prompt = None;
            handle.send(ev);
        }
    }
    let session = handle.join().map_err(|e| anyhow!("{e}"))?;
    if verbose {
        for t in &session.trials()[printed.unwrap_or(0).min(session.trials().len())..] {
            println!("{}", trial_line(t));
        }
    }
    Ok((session, stop))
}

/// The terminal's lines, read on their own thread (`None` at the end of input).
fn stdin_lines() -> std::sync::mpsc::Receiver<Option<String>> {
    let (tx, rx) = std::sync::mpsc::channel();
    let spawned = std::thread::Builder::new().name("stdin".into()).spawn(move || {
        let stdin = std::io::stdin();
        loop {
            let mut line = String::new();
            let got = stdin.lock().read_line(&mut line);
            let end = matches!(got, Ok(0) | Err(_));
            if tx.send((!end).then_some(line)).is_err() || end {
                return;
            }
        }
    });
    if let Err(e) = spawned {
        eprintln!("note: cannot read the terminal ({e}): answer in the GUI or TUI instead");
    }
    rx
}

/// Prints a line for every trial completed since the last call: the detailed one for the
/// trial the view shows, a short one from the cost curve for any other.
fn print_progress(snap: &Snapshot, printed: &mut Option<usize>, verbose: bool) {
    let from = printed.get_or_insert(0);
    let v = &snap.view;
    if !verbose {
        *from = v.costs.len();
        return;
    }
    for c in &v.costs[(*from).min(v.costs.len())..] {
        match v.trial.as_ref().filter(|t| !t.in_flight && t.index == c.trial) {
            Some(t) => println!("{}", view_trial_line(t)),
            None => println!(
                "trial {:3} (epoch {}): {}",
                c.trial + 1,
                c.epoch + 1,
                c.cost_g.map(|g| format!("cost {g:6.1} g")).unwrap_or_else(|| format!("{} (gap)", c.status.word()))
            ),
        }
    }
    *from = v.costs.len();
}

fn view_trial_line(t: &pourlab::session::view::TrialView) -> String {
    let rec = SessionTrial {
        index: t.index,
        epoch: t.epoch,
        stage: t.stage,
        goal: t.goal,
        tilt_attempts: t.attempts.clone(),
        readings: t.readings.clone(),
        decisions: t.decisions.clone(),
        faults: t.faults.clone(),
        accepted_g: t.readings.last().and_then(|r| r.grams).filter(|_| t.status == TrialStatus::Accepted),
        cost_g: t.cost_g,
        status: t.status,
        ..SessionTrial::default()
    };
    trial_line(&rec)
}

/// `pourlab check-session FILE [--digest] [--csv OUT] [--png OUT]`.
pub fn check(path: &Path, digest: bool, csv_out: Option<&Path>, png_out: Option<&Path>) -> Result<()> {
    let f = read_session(path)?;
    let s = f.restore().map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let c = f.record.counts();
    println!("{}: format {}, {:?}", path.display(), f.format_version, f.status);
    println!(
        "trials {} (accepted {}, rejected {}, skipped {}), interrupted {}, readings {}, faults {}",
        f.record.trials.len(),
        c.accepted,
        c.rejected,
        c.skipped,
        c.interrupted,
        c.readings,
        c.faults
    );
    let mut by_kind: Vec<(pourlab::session::fault::FaultKind, usize)> = Vec::new();
    let all =
        f.record.trials.iter().chain(&f.record.interrupted).flat_map(|t| &t.faults).chain(&f.record.session_faults);
    for rec in all {
        match by_kind.iter_mut().find(|(k, _)| *k == rec.kind) {
            Some((_, n)) => *n += 1,
            None => by_kind.push((rec.kind, 1)),
        }
    }
    if !by_kind.is_empty() {
        let list: Vec<String> = by_kind.iter().map(|(k, n)| format!("{k} {n}")).collect();
        println!("faults by kind: {}", list.join(", "));
    }
    let all =
        f.record.trials.iter().chain(&f.record.interrupted).flat_map(|t| &t.faults).chain(&f.record.session_faults);
    let mut lost: Vec<(&'static str, usize, String)> = Vec::new();
    for (rec, cause) in all.filter_map(|r| r.cause.as_ref().map(|c| (r, c))) {
        match lost.iter_mut().find(|(w, _, _)| *w == cause.word()) {
            Some((_, n, _)) => *n += 1,
            None => lost.push((cause.word(), 1, format!("{} at {:.1} s: {cause}", rec.kind, rec.at_s))),
        }
    }
    if !lost.is_empty() {
        let list: Vec<String> = lost.iter().map(|(w, n, first)| format!("{w} {n} (first: {first})")).collect();
        println!("links lost by cause: {}", list.join("; "));
    }
    let reading_errors: Vec<&str> = f
        .record
        .trials
        .iter()
        .chain(&f.record.interrupted)
        .flat_map(|t| &t.readings)
        .filter_map(|r| r.error.as_deref())
        .collect();
    if !reading_errors.is_empty() {
        println!("reading errors {}: {}", reading_errors.len(), reading_errors.join("; "));
    }
    for snap in &f.snapshots {
        println!(
            "epoch {}: test cost {}",
            snap.epoch + 1,
            snap.test_cost_g.map(|c| format!("{c:.1} g")).unwrap_or("missing".into())
        );
    }
    println!("learner snapshots match the recorded trials");
    if digest {
        println!("digest {:016x}", s.digest());
    }
    if let Some(out) = csv_out {
        export_csv(&f, out)?;
        println!("wrote {}", out.display());
    }
    if let Some(out) = png_out {
        export_png(&f, out)?;
        println!("wrote {}", out.display());
    }
    Ok(())
}

/// Plain `pourlab`: a short session against the simulated devices, as fast as possible.
pub fn demo() -> Result<()> {
    let mut cfg = SessionConfig { name: "demo".into(), policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 4;
    println!("pourlab {} — demo session against the simulated PA-10 and scale", env!("CARGO_PKG_VERSION"));
    println!(
        "(combined VFA goal + PI² shape learning, robot settings: T = 300, τ = 2; scale ±{} g, one false zero in {})\n",
        cfg.sim.noise_g, cfg.sim.false_zero_one_in
    );
    std::fs::create_dir_all("out").context("creating ./out")?;
    let out = PathBuf::from("out/demo-session.ron");
    let total = (cfg.schedule.epochs * (cfg.schedule.explore_trials + 1)) as u64;
    let session = Session::new(cfg).map_err(|e| anyhow!("{e}"))?;
    let devices = Box::new(SimDevices::new(session.config()));
    let handle = runner::spawn(
        session,
        devices,
        Box::new(FileStorage::new(&out)),
        RunnerOptions { pace: Pace::AsFastAsPossible, start: true },
    )
    .context("starting the session's worker thread")?;
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} trials").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut epochs_printed = 0;
    let mut stop = None;
    follow(&handle, |snap| {
        let v = &snap.view;
        pb.set_position(v.progress.trials_done as u64);
        for e in &v.epoch_tests[epochs_printed..] {
            let in_epoch: Vec<_> = v.costs.iter().filter(|c| c.epoch == e.epoch).collect();
            let gaps = in_epoch.iter().filter(|c| c.cost_g.is_none()).count();
            let goal = v.goals.iter().find(|g| g.trial == e.trial).map(|g| g.goal).unwrap_or_default();
            pb.suspend(|| {
                println!(
                    "epoch {}: test cost {} spilled, goal y {:+.3} m z {:+.3} m, {} trials ({} gaps from bad readings)",
                    e.epoch + 1,
                    e.cost_g.map(|c| format!("{c:5.1} g")).unwrap_or("missing".into()),
                    goal[0],
                    goal[1],
                    in_epoch.len(),
                    gaps
                )
            });
        }
        epochs_printed = v.epoch_tests.len();
        if let Some(p) = v.prompt.as_ref().filter(|_| stop.is_none() && !snap.runner.done) {
            stop = Some(question(p));
            handle.control(Control::Shutdown);
        }
    });
    pb.finish_and_clear();
    let session = handle.join().map_err(|e| anyhow!("{e}"))?;
    if let Some(why) = stop {
        bail!("the demo stopped: {why}");
    }
    if session.state() != State::Finished {
        bail!("the demo stopped in state {:?}", session.state());
    }
    println!(
        "\nsaved {} — look at it with `{p} replay {} --tui` (or `{p} check-session {}` for a summary)",
        out.display(),
        out.display(),
        out.display(),
        p = crate::invocation()
    );
    println!(
        "next: `{p} experiment fig5 --out out`, `{p} run --config sessions/sim-robot.ron --out s.ron --sim --auto-accept`, `{p} --help`",
        p = crate::invocation()
    );
    Ok(())
}

/// An address a client can connect to: a listener on every interface (`0.0.0.0`, `::`)
/// is reached on the loopback address of its family.
fn connectable(a: std::net::SocketAddr) -> std::net::SocketAddr {
    use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr};
    match a.ip() {
        IpAddr::V4(ip) if ip.is_unspecified() => SocketAddr::new(IpAddr::V4(Ipv4Addr::LOCALHOST), a.port()),
        IpAddr::V6(ip) if ip.is_unspecified() => SocketAddr::new(IpAddr::V6(Ipv6Addr::LOCALHOST), a.port()),
        _ => a,
    }
}

/// Options of `pourlab sim-hardware`.
pub struct SimHardwareOptions {
    /// Address of the scale simulator on TCP; `127.0.0.1:4001` when no device is given at all.
    pub scale_tcp: Option<String>,
    /// Scale on a pseudo-terminal.
    pub scale_pty: bool,
    /// Address of the bridge simulator on TCP; `127.0.0.1:4002` when no device is given at all.
    pub robot_tcp: Option<String>,
    /// The `--faults` spec for both simulators (`scale.`/`robot.` prefixes pick one).
    pub faults: String,
    /// Seed of faults and noise.
    pub seed: u64,
    /// Session config whose pouring set-up is simulated.
    pub config: Option<PathBuf>,
    /// Hardware config whose limits the bridge enforces.
    pub hardware: Option<PathBuf>,
    /// Simulated time per wall second.
    pub time_scale: f64,
    /// Stop after this long (s).
    pub for_s: Option<f64>,
}

/// `pourlab sim-hardware`: the scale and bridge simulators until interrupted.
pub fn sim_hardware(o: SimHardwareOptions) -> Result<()> {
    let session = match &o.config {
        Some(p) => read_config(p)?,
        None => SessionConfig::default(),
    };
    let limits = match &o.hardware {
        Some(p) => read_hardware(p)?.limits,
        None => HardwareConfig::default().limits,
    };
    let none_given = o.scale_tcp.is_none() && !o.scale_pty && o.robot_tcp.is_none();
    let opts = LabOptions {
        scale_tcp: if none_given { Some("127.0.0.1:4001".into()) } else { o.scale_tcp.clone() },
        scale_pty: o.scale_pty,
        robot_tcp: if none_given { Some("127.0.0.1:4002".into()) } else { o.robot_tcp.clone() },
        faults: o.faults.clone(),
        seed: o.seed,
        time_scale: o.time_scale,
        session,
        limits,
    };
    let lab = Lab::start(&opts)?;
    println!("pourlab sim-hardware — simulated devices speaking the real protocols (seed {})", o.seed);
    for (what, a) in [("scale", lab.scale_addr()), ("bridge", lab.robot_addr())] {
        if let Some(a) = a.filter(|a| !a.ip().is_loopback()) {
            println!(
                "warning: the simulated {what} listens on {a}, beyond this machine: anyone who can reach it can \
                 drive the simulator"
            );
        }
    }
    let mut scale_url = None;
    let scale_addr = lab.scale_addr().map(connectable);
    let robot_addr = lab.robot_addr().map(connectable);
    if let Some(a) = scale_addr {
        println!("scale (MT-SICS) on tcp://{a}");
        scale_url = Some(format!("tcp://{a}"));
    }
    if let Some(p) = lab.scale_pty() {
        println!("scale (MT-SICS) on serial://{}", p.display());
        scale_url.get_or_insert(format!("serial://{}", p.display()));
    }
    if let Some(a) = robot_addr {
        println!("robot bridge (hardware/PROTOCOL.md) on tcp://{a}");
    }
    let (sf, rf) = lab.faults();
    println!("faults: scale {sf}; robot {rf}");
    if o.time_scale != 1.0 {
        println!(
            "time runs {}× faster than the wall clock: run the session with --speed {}",
            o.time_scale, o.time_scale
        );
    }
    if let (Some(s), Some(r)) = (scale_url, robot_addr) {
        let speed = if o.time_scale != 1.0 { format!(" --speed {}", o.time_scale) } else { String::new() };
        // the hint names the files this simulator was started with
        let config = o.config.as_ref().map_or("sessions/sim-robot.ron".into(), |p| p.display().to_string());
        let hardware = o.hardware.as_ref().map(|p| format!(" --hardware {}", p.display())).unwrap_or_default();
        println!(
            "connect: {} run --config {config} --out hw-sim.ron --scale {s} --robot tcp://{r}{hardware}{speed} \
             --auto-accept",
            crate::invocation()
        );
    }
    let t0 = std::time::Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(100));
        if o.for_s.is_some_and(|f| t0.elapsed().as_secs_f64() >= f) {
            break;
        }
    }
    lab.stop();
    println!("stopped");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_config_that_names_only_the_robot_is_a_real_session_and_opening_it_names_the_scale() {
        let mut cfg = SessionConfig::default();
        let args = DeviceArgs::default();
        assert!(!args.real(&cfg), "nothing named: the simulators");
        cfg.hardware.robot = Some("tcp://127.0.0.1:1".into());
        assert!(args.real(&cfg), "the robot named in the config: never a simulator");
        let Err(e) = open_devices(&args, &cfg, 1.0) else { panic!("the scale is missing") };
        assert!(e.to_string().contains("the robot is named (tcp://127.0.0.1:1) but no scale"), "{e}");
        assert!(!DeviceArgs { sim: true, ..args }.real(&cfg), "--sim wins");
    }
}
