//! `pourlab gui`, `pourlab tui`, `pourlab replay` and plain `pourlab`: start a runner (or a
//! timeline) and open the GUI or the terminal UI on it.

use std::path::{Path, PathBuf};

use std::io::IsTerminal as _;

use anyhow::{Context, Result, anyhow, bail};
use pourlab::session::config::{Policy, SessionConfig};
use pourlab::session::machine::Session;
use pourlab::session::sim::SimDevices;
use pourlab_hardware::devices::Devices;
use pourlab_hardware::runner::{self, Pace, RunnerOptions};
use pourlab_hardware::storage::FileStorage;

use crate::files::{read_config, read_session};
use crate::front::Front;
use crate::gui::{self, DEMO_SPEED, GuiApp, Replay};
use crate::session_cmd::{DeviceArgs, open_devices};
use crate::tui::{self, TuiApp};

/// The demo configuration: 9 epochs of the combined learner against the simulated robot,
/// decided by the headless policy (the operator may still pause, stop, e-stop …).
pub fn demo_config() -> SessionConfig {
    let mut cfg = SessionConfig { name: "demo".into(), policy: Policy::headless(), ..SessionConfig::default() };
    cfg.schedule.epochs = 9;
    cfg
}

/// Which operator UI a command opens: the egui window or the ratatui terminal UI.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ui {
    /// The egui window ([`GuiApp`]); plain `pourlab` picks it when a display is available.
    Gui,
    /// The terminal UI ([`TuiApp`]); plain `pourlab` picks it without a display, on a terminal.
    Tui,
}

/// A live GUI over `session`, saved to `out`, at `speed` (session seconds per wall second).
pub fn live_app(session: Session, out: &Path, speed: f64) -> Result<GuiApp> {
    let front = live_front(session, out, speed)?;
    Ok(GuiApp { front, ui: Default::default() })
}

/// A front end over a runner on `session` with the simulated devices, saved to `out`, at
/// `speed`.
pub fn live_front(session: Session, out: &Path, speed: f64) -> Result<Front> {
    let devices = Box::new(SimDevices::new(session.config()));
    live_front_on(session, devices, out, speed)
}

/// A front end over a runner on `session` with `devices`, saved to `out`, at `speed`.
pub fn live_front_on(session: Session, devices: Box<dyn Devices>, out: &Path, speed: f64) -> Result<Front> {
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let handle = runner::spawn(
        session,
        devices,
        Box::new(FileStorage::new(out)),
        RunnerOptions { pace: Pace::RealTime { speed }, start: true },
    )
    .context("starting the session's worker thread")?;
    Ok(Front::live(handle, Some(out.to_path_buf()), Some(speed)))
}

fn open(front: Front, which: Ui, title: &str) -> Result<()> {
    match which {
        Ui::Gui => gui::run(GuiApp { front, ui: Default::default() }, title),
        Ui::Tui => tui::run(TuiApp::new(front)),
    }
}

/// The demo in the GUI or the terminal UI.
pub fn demo(which: Ui, out: Option<PathBuf>) -> Result<()> {
    let name = if which == Ui::Gui { "out/gui-demo-session.ron" } else { "out/tui-demo-session.ron" };
    let out = out.unwrap_or_else(|| PathBuf::from(name));
    let session = Session::new(demo_config()).map_err(|e| anyhow!("{e}"))?;
    let front = live_front(session, &out, DEMO_SPEED)?;
    open(front, which, "pourlab — demo session (simulated PA-10 and scale)")
}

/// A front end on the devices `args` name (real ones lock the pace at 1×).
fn front_on(session: Session, args: &DeviceArgs, out: &Path) -> Result<Front> {
    if !args.real(session.config()) {
        return live_front(session, out, 1.0);
    }
    let (devices, flags) = open_devices(args, session.config(), 1.0)?;
    let mut front = live_front_on(session, devices, out, 1.0)?;
    front.pace_locked = true;
    front.resume_flags = flags;
    Ok(front)
}

/// `pourlab gui|tui [--demo] [--session FILE] [--config FILE] [--out FILE] [--scale URL
/// --robot URL [--hardware FILE]]`.
pub fn live(
    which: Ui,
    devices: DeviceArgs,
    session: Option<PathBuf>,
    config: Option<PathBuf>,
    out: Option<PathBuf>,
) -> Result<()> {
    match (session, config) {
        (Some(file), _) => {
            let f = read_session(&file)?;
            if !f.status.is_resumable() {
                return replay(which, &file, None);
            }
            let s = f.restore().map_err(|e| anyhow!("{}: {e}", file.display()))?;
            let out = out.unwrap_or(file);
            let front = front_on(s, &devices, &out)?;
            open(front, which, &format!("pourlab — {}", out.display()))
        }
        (None, Some(cfg)) => {
            let c = read_config(&cfg)?;
            let out = out.unwrap_or_else(|| PathBuf::from("out/gui-session.ron"));
            if out.exists() {
                bail!(
                    "{} exists: continue it with `pourlab gui --session {}` or give another --out",
                    out.display(),
                    out.display()
                );
            }
            let s = Session::new(c).map_err(|e| anyhow!("{}: {e}", cfg.display()))?;
            let front = front_on(s, &devices, &out)?;
            open(front, which, &format!("pourlab — {}", out.display()))
        }
        (None, None) if devices.real(&SessionConfig::default()) => {
            bail!("--scale/--robot run a session: give --config FILE (a new one) or --session FILE (to continue)")
        }
        (None, None) => demo(which, out),
    }
}

/// `pourlab replay FILE [--gui | --tui] [--compare OTHER]`.
pub fn replay(which: Ui, file: &Path, compare: Option<&Path>) -> Result<()> {
    let f = read_session(file)?;
    let r = Replay::new(f, file.display().to_string())?;
    // the files first (a wrong file is the more useful error), then the mode
    let compared = match compare {
        Some(c) => {
            let other = read_session(c)?;
            let v = pourlab::session::replay::Timeline::new(other)
                .and_then(|t| t.view(usize::MAX))
                .map_err(|e| anyhow!("{}: {e}", c.display()))?;
            Some((c.display().to_string(), v.costs))
        }
        None => None,
    };
    if which == Ui::Tui {
        if compared.is_some() {
            return Err(WrongMode(format!(
                "`--compare` is drawn by the GUI only: `pourlab replay {} --compare …` with a display, or \
                 `pourlab check-session` on each file",
                file.display()
            ))
            .into());
        }
        needs_terminal(
            "`pourlab replay --tui`",
            &format!("run it in a terminal, or `pourlab check-session {}` for a summary", file.display()),
        )?;
        return tui::run(TuiApp::new(Front::replay(r)));
    }
    needs_display("`pourlab replay`", &format!("use `pourlab replay {} --tui` in a terminal", file.display()))?;
    let mut app = GuiApp::replay(r);
    app.ui.compare = compared;
    gui::run(app, &format!("pourlab — replay of {}", file.display()))
}

/// A front end asked for where it cannot run (a TUI without a terminal, a GUI without a
/// display): exit 2, with the mode that would work.
#[derive(Debug)]
pub struct WrongMode(pub String);

impl std::fmt::Display for WrongMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for WrongMode {}

/// Refuses to start a terminal UI without a terminal, saying what to use instead.
pub fn needs_terminal(what: &str, instead: &str) -> Result<()> {
    if std::io::stdout().is_terminal() && std::io::stdin().is_terminal() {
        return Ok(());
    }
    Err(WrongMode(format!("{what} needs a terminal (stdin and stdout are not both one): {instead}")).into())
}

/// Refuses to start the GUI without a display, saying what to use instead.
pub fn needs_display(what: &str, instead: &str) -> Result<()> {
    if gui::display_available() {
        return Ok(());
    }
    Err(WrongMode(format!("{what} needs a display (neither DISPLAY nor WAYLAND_DISPLAY is set): {instead}")).into())
}
