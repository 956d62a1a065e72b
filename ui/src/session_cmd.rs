//! `pourlab run`, `pourlab run --resume`, `pourlab check-session` and the default demo:
//! the shell around the core's session state machine for simulated devices, with atomic
//! autosave after every trial.

use std::io::{BufRead, Write as _};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use indicatif::{ProgressBar, ProgressStyle};
use pourlab::session::config::{FlaggedPolicy, Policy, SessionConfig};
use pourlab::session::file::{SessionFile, SessionStatus};
use pourlab::session::machine::{Event, OperatorEvent, Prompt, Session, State};
use pourlab::session::record::{SessionTrial, TrialStatus};
use pourlab::session::sim::{Harness, Operator, headless_operator};

/// Writes `text` to `path` atomically: temporary file in the same directory, fsync,
/// rename over the target, fsync the directory. A crash leaves the old or the new file,
/// never a torn one.
pub fn write_atomic(path: &Path, text: &str) -> Result<()> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| anyhow!("{} has no file name", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    {
        let mut f = std::fs::File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        f.write_all(text.as_bytes()).with_context(|| format!("writing {}", tmp.display()))?;
        f.sync_all().with_context(|| format!("syncing {}", tmp.display()))?;
    }
    std::fs::rename(&tmp, path).with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        // directory fsync makes the rename durable; not every platform supports it
        let _ = d.sync_all();
    }
    Ok(())
}

/// Reads a session file; errors name the file, line and column.
pub fn read_session(path: &Path) -> Result<SessionFile> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    SessionFile::from_ron(&text).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// Reads a session configuration (RON); errors name the file, line and column.
pub fn read_config(path: &Path) -> Result<SessionConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let cfg: SessionConfig = ron::from_str(&text)
        .map_err(|e| anyhow!("{}:{}:{}: {}", path.display(), e.span.start.line, e.span.start.col, e.code))?;
    cfg.validate().map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(cfg)
}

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
    if t.tilt_attempts.len() > 1 {
        notes.push(format!("{} tilt attempts", t.tilt_attempts.len()));
    }
    if !t.faults.is_empty() {
        notes.push(format!("{} fault(s)", t.faults.len()));
    }
    notes.extend(t.learner_notes.iter().cloned());
    let notes = if notes.is_empty() { String::new() } else { format!("  [{}]", notes.join(", ")) };
    format!("trial {:3} (epoch {}, {stage:7}): {what}{notes}", t.index + 1, t.epoch + 1)
}

/// An operator at the terminal: answers prompts from standard input.
fn terminal_operator() -> Box<Operator<'static>> {
    Box::new(|p: &Prompt, _s: &Session| {
        let question = match p {
            Prompt::PrepareTrial { trial } => {
                format!("trial {}: refill the bottle, empty the glass, press Enter (s = skip, q = abort) ", trial + 1)
            }
            Prompt::DecideReading { trial, grams, flags } => format!(
                "trial {}: reading {} {:?} — a = accept, r = reject, t = retry, or type grams: ",
                trial + 1,
                grams.map(|g| format!("{g:.1} g")).unwrap_or("missing".into()),
                flags
            ),
            Prompt::Fault { kind, message, .. } => {
                format!("FAULT: {kind}: {message} — y = retry the trial, s = skip it, q = abort: ")
            }
            Prompt::TiltGivenUp { trial, attempts } => {
                println!("trial {}: no trajectory passed the tilt check in {attempts} attempts; skipped", trial + 1);
                return None;
            }
            Prompt::Paused => {
                println!("paused");
                return None;
            }
        };
        print!("{question}");
        let _ = std::io::stdout().flush();
        let mut line = String::new();
        if std::io::stdin().lock().read_line(&mut line).unwrap_or(0) == 0 {
            return Some(OperatorEvent::Abort);
        }
        let a = line.trim();
        Some(match (p, a) {
            (_, "q") => OperatorEvent::Abort,
            (_, "s") => OperatorEvent::SkipTrial,
            (Prompt::PrepareTrial { .. }, _) => OperatorEvent::BottleRefilled,
            (Prompt::Fault { .. }, _) => OperatorEvent::RetryTrial,
            (_, "a") => OperatorEvent::AcceptReading,
            (_, "r") => OperatorEvent::RejectReading,
            (_, "t") => OperatorEvent::RetryReading,
            (_, g) => match g.parse::<f64>() {
                Ok(grams) => OperatorEvent::EnterReading { grams },
                Err(_) => OperatorEvent::RetryReading,
            },
        })
    })
}

/// Options of `pourlab run`.
pub struct RunOptions {
    /// Session configuration (new sessions).
    pub config: Option<PathBuf>,
    /// Session file to continue.
    pub resume: Option<PathBuf>,
    /// Where to save (default: the resumed file).
    pub out: Option<PathBuf>,
    /// Simulated devices.
    pub sim: bool,
    /// Real scale URL.
    pub scale: Option<String>,
    /// Real robot bridge URL.
    pub robot: Option<String>,
    /// Accept valid readings without asking; flagged ones are retried, then rejected.
    pub auto_accept: bool,
    /// Override the number of epochs.
    pub epochs: Option<usize>,
    /// Print one line per trial.
    pub verbose: bool,
}

/// `pourlab run`.
pub fn run(opts: RunOptions) -> Result<Session> {
    if !opts.sim {
        let what = match (&opts.scale, &opts.robot) {
            (Some(s), Some(r)) => format!("scale {s}, robot {r}"),
            _ => "real devices".into(),
        };
        bail!(
            "{what}: the hardware drivers (MT-SICS scale, PA-10 bridge) are not part of this version; run with --sim"
        );
    }
    let (session, out) = match (&opts.resume, &opts.config) {
        (Some(file), _) => {
            let f = read_session(file)?;
            if f.status == SessionStatus::Finished {
                bail!("{}: the session is finished ({} trials); nothing to resume", file.display(), f.trials.len());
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
                s = Session::restore(cfg, f.trials.clone(), f.interrupted.clone(), f.session_faults.clone())
                    .map_err(|e| anyhow!("{}: {e}", file.display()))?;
            }
            println!("resuming {} after {} trials", file.display(), s.trials().len());
            (s, opts.out.clone().unwrap_or_else(|| file.clone()))
        }
        (None, Some(cfg_path)) => {
            let mut cfg = read_config(cfg_path)?;
            if let Some(e) = opts.epochs {
                cfg.schedule.epochs = e.max(1);
            }
            if opts.auto_accept {
                cfg.policy = Policy::headless();
            } else {
                cfg.policy.on_flagged = FlaggedPolicy::Ask;
            }
            let out = opts.out.clone().ok_or_else(|| anyhow!("--out FILE.ron is required for a new session"))?;
            (Session::new(cfg).map_err(|e| anyhow!("{}: {e}", cfg_path.display()))?, out)
        }
        (None, None) => bail!("give --config FILE for a new session or --resume FILE.ron"),
    };
    let operator = if session.config().policy.auto_accept { headless_operator() } else { terminal_operator() };
    let mut h = Harness::new(session, operator);
    let out_for_hook = out.clone();
    let verbose = opts.verbose;
    let mut printed = h.session.trials().len();
    let save_error: std::rc::Rc<std::cell::RefCell<Option<anyhow::Error>>> = Default::default();
    {
        let err = save_error.clone();
        h.save_hook = Some(Box::new(move |file: &SessionFile| {
            let r = file.to_ron().map_err(|e| anyhow!("{e}")).and_then(|t| write_atomic(&out_for_hook, &t));
            if let Err(e) = r {
                err.borrow_mut().get_or_insert(e);
            }
            if verbose {
                for t in &file.trials[printed.min(file.trials.len())..] {
                    println!("{}", trial_line(t));
                }
            }
            printed = file.trials.len();
        }));
    }
    if h.session.state() != State::Finished {
        h.feed(Event::Operator(OperatorEvent::Start)).map_err(|e| anyhow!("{e}"))?;
    }
    h.run(usize::MAX);
    // the final state (finished or waiting) is saved too
    let file = h.session.to_file(h.now_s);
    drop(h.save_hook.take());
    if let Some(e) = save_error.borrow_mut().take() {
        return Err(e.context(format!("autosaving {}", out.display())));
    }
    write_atomic(&out, &file.to_ron().map_err(|e| anyhow!("{e}"))?)?;
    let s = h.session;
    println!(
        "{}: {} trials, {} epochs, digest {:016x}, saved to {}",
        if s.state() == State::Finished { "finished" } else { "stopped" },
        s.trials().len(),
        s.snapshots().len(),
        s.digest(),
        out.display()
    );
    Ok(s)
}

/// Writes every trial of a session as CSV (one row per trial, gaps as empty cells).
pub fn export_csv(f: &SessionFile, out: &Path) -> Result<()> {
    let mut w = csv::Writer::from_path(out).with_context(|| format!("creating {}", out.display()))?;
    w.write_record([
        "trial",
        "epoch",
        "kind",
        "status",
        "goal_y_m",
        "goal_z_m",
        "goal_phi_rad",
        "accepted_g",
        "cost_g",
        "readings",
        "tilt_attempts",
        "faults",
        "started_s",
        "finished_s",
    ])?;
    let opt = |v: Option<f64>| v.map(|x| format!("{x:.3}")).unwrap_or_default();
    for t in &f.trials {
        w.write_record([
            (t.index + 1).to_string(),
            (t.epoch + 1).to_string(),
            t.stage.map(|s| s.kind()).unwrap_or("").to_string(),
            format!("{:?}", t.status).to_lowercase(),
            format!("{:.5}", t.goal[0]),
            format!("{:.5}", t.goal[1]),
            format!("{:.5}", t.goal[2]),
            opt(t.accepted_g),
            opt(t.cost_g),
            t.readings.len().to_string(),
            t.tilt_attempts.len().to_string(),
            t.faults.len().to_string(),
            format!("{:.3}", t.started_s),
            format!("{:.3}", t.finished_s),
        ])?;
    }
    w.flush()?;
    Ok(())
}

/// Draws the session's cost curve (gaps for rejected readings, tests as red dots).
pub fn export_png(f: &SessionFile, out: &Path) -> Result<()> {
    use crate::plot::{COLORS, Panel, Series, panels_png};
    let mut timeline = pourlab::session::replay::Timeline::new(f.clone()).map_err(|e| anyhow!("{e}"))?;
    let frame = timeline.frame(usize::MAX);
    let all: Vec<(f64, f64)> =
        frame.costs.iter().map(|c| ((c.trial + 1) as f64, c.cost_g.unwrap_or(f64::NAN))).collect();
    let tests: Vec<(f64, f64)> =
        frame.costs.iter().filter(|c| c.test).map(|c| ((c.trial + 1) as f64, c.cost_g.unwrap_or(f64::NAN))).collect();
    let panel = Panel {
        title: format!("{} — spilled per trial", f.config.name),
        x_label: "trial".into(),
        y_label: "spilled [g] (eq. 14)".into(),
        series: vec![
            Series {
                label: "all trials (gaps: rejected readings)".into(),
                points: &all,
                color: COLORS[0],
                dots: false,
            },
            Series { label: "noise-free test".into(), points: &tests, color: COLORS[1], dots: true },
        ],
    };
    panels_png(out, &[panel], 1, 900, 450)
}

/// `pourlab check-session FILE [--digest] [--csv OUT] [--png OUT]`.
pub fn check(path: &Path, digest: bool, csv_out: Option<&Path>, png_out: Option<&Path>) -> Result<()> {
    let f = read_session(path)?;
    let s = f.restore().map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let count = |st: TrialStatus| f.trials.iter().filter(|t| t.status == st).count();
    let readings: usize = f.trials.iter().map(|t| t.readings.len()).sum();
    let faults: usize = f.trials.iter().map(|t| t.faults.len()).sum::<usize>() + f.session_faults.len();
    println!("{}: format {}, {:?}", path.display(), f.format_version, f.status);
    println!(
        "trials {} (accepted {}, rejected {}, skipped {}), interrupted {}, readings {readings}, faults {faults}",
        f.trials.len(),
        count(TrialStatus::Accepted),
        count(TrialStatus::Rejected),
        count(TrialStatus::Skipped),
        f.interrupted.len()
    );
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

/// Plain `pourlab`: a short session against the simulated devices.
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
    let mut h = Harness::new(Session::new(cfg).map_err(|e| anyhow!("{e}"))?, headless_operator());
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} trials").unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let out_hook = out.clone();
    let pb_hook = pb.clone();
    let mut epochs_printed = 0;
    let save_error: std::rc::Rc<std::cell::RefCell<Option<anyhow::Error>>> = Default::default();
    let err_hook = save_error.clone();
    h.save_hook = Some(Box::new(move |file: &SessionFile| {
        pb_hook.set_position(file.trials.len() as u64);
        for snap in &file.snapshots[epochs_printed..] {
            let in_epoch: Vec<&SessionTrial> = file.trials.iter().filter(|t| t.epoch == snap.epoch).collect();
            let gaps = in_epoch.iter().filter(|t| t.status != TrialStatus::Accepted).count();
            pb_hook.suspend(|| {
                println!(
                    "epoch {}: test cost {} spilled, goal y {:+.3} m z {:+.3} m, {} trials ({} gaps from bad readings)",
                    snap.epoch + 1,
                    snap.test_cost_g.map(|c| format!("{c:5.1} g")).unwrap_or("missing".into()),
                    snap.goal[0],
                    snap.goal[1],
                    in_epoch.len(),
                    gaps
                )
            });
        }
        epochs_printed = file.snapshots.len();
        if let Err(e) = file.to_ron().map_err(|e| anyhow!("{e}")).and_then(|t| write_atomic(&out_hook, &t)) {
            err_hook.borrow_mut().get_or_insert(e);
        }
    }));
    h.feed(Event::Operator(OperatorEvent::Start)).map_err(|e| anyhow!("{e}"))?;
    h.run(usize::MAX);
    pb.finish_and_clear();
    drop(h.save_hook.take());
    if let Some(e) = save_error.borrow_mut().take() {
        return Err(e.context(format!("autosaving {}", out.display())));
    }
    println!("\nsaved {} — replay with `pourlab check-session {}`", out.display(), out.display());
    println!(
        "next: `pourlab experiment fig5 --out out`, `pourlab run --config sessions/sim-robot.ron --out s.ron --sim --auto-accept`, `pourlab --help`"
    );
    Ok(())
}
