//! `pourlab` — the lab tool's command line.
//!
//! Subcommands run the papers' experiments, fit demonstrations, and run or replay
//! operator sessions in the GUI, the TUI or a plain terminal. All numerics live in the
//! `pourlab` core crate; this binary only reads and writes files, draws, and spreads runs
//! over threads.

use std::io::IsTerminal as _;

use pourlab_ui::gui_cmd::Ui;
use pourlab_ui::{demo, fig2, gui, gui_cmd, learning, session_cmd};

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand, ValueEnum};
use pourlab::dmp::Order;
use pourlab::lfd::FitMethod;

#[derive(Parser)]
#[command(
    name = "pourlab",
    version,
    about = "Teach a robot arm to pour: DMPs, PI²/NAC shape learning, VFA goal learning",
    long_about = "Teach a robot arm to pour: DMPs, PI²/NAC shape learning, VFA goal learning.\n\n\
        Without a subcommand, `pourlab` runs a demo session against the simulated arm and scale: \
        in the GUI when a display is available, in the terminal UI when run in a terminal, \
        and as printed lines otherwise."
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Run one of the papers' experiments and write its CSV and PNG.
    Experiment {
        /// Which experiment (RAS fig. 2–8, the Humanoids planes, the comparisons).
        name: ExperimentName,
        /// Number of independent runs (experiments with runs), 1 or more.
        #[arg(long, allow_negative_numbers = true, value_parser = count)]
        runs: Option<usize>,
        /// Seed of the whole experiment.
        #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = seed)]
        seed: u64,
        /// Output directory (created if missing).
        #[arg(long, default_value = "out")]
        out: PathBuf,
        /// Worker threads, 1 or more (default: all cores). Results do not depend on it.
        #[arg(long, allow_negative_numbers = true, value_parser = count)]
        threads: Option<usize>,
    },
    /// Fit one DMP per column of a demonstration CSV (columns t,y,z,phi).
    FitDemo {
        /// The demonstration: a CSV with a header `t,y,z,phi`, one row per sample (s, m, rad).
        demo: PathBuf,
        /// DMP order: 2 (RAS eq. 1–2) or 3 (Humanoids eq. 4: acceleration continuous when
        /// sequenced).
        #[arg(long, default_value = "2", value_parser = ["2", "3"])]
        order: String,
        /// Number of kernels L, 1 or more.
        #[arg(long, default_value_t = 15, allow_negative_numbers = true, value_parser = count)]
        kernels: usize,
        /// How the weights are fitted to the target forcing.
        #[arg(long, value_enum, default_value_t = Method::Ls)]
        method: Method,
        /// Temporal scaling τ in seconds (> 0).
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = positive)]
        tau: f64,
        /// Kernel width σ_D (> 0; default: 0.6 × centre spacing, Table 1's ratio).
        #[arg(long, allow_negative_numbers = true, value_parser = positive)]
        sigma_d: Option<f64>,
        /// Output RON file of the DMP set (an existing file is kept unless --force).
        #[arg(long)]
        out: PathBuf,
        /// Overwrite --out if it exists.
        #[arg(long)]
        force: bool,
    },
    /// Run a real-robot session (simulated devices with --sim), saving after every trial.
    #[command(after_help = RUN_KEYS)]
    Run {
        /// Session configuration (RON), for a new session.
        #[arg(long, conflicts_with = "resume")]
        config: Option<PathBuf>,
        /// Continue a saved session (its configuration is inside).
        #[arg(long)]
        resume: Option<PathBuf>,
        /// Session file to write (default for --resume: the same file).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Use the simulated robot and scale (pouring model, ±10 g, false zeros).
        #[arg(long)]
        sim: bool,
        /// Scale URL (serial:///dev/ttyUSB0 or tcp://host:port).
        #[arg(long, conflicts_with = "sim")]
        scale: Option<String>,
        /// Robot bridge URL (tcp://host:port).
        #[arg(long, conflicts_with = "sim")]
        robot: Option<String>,
        /// Accept valid readings without asking; flagged ones are retried, then rejected.
        #[arg(long)]
        auto_accept: bool,
        /// Number of epochs, 1 or more (overrides the configuration).
        #[arg(long, allow_negative_numbers = true, value_parser = count)]
        epochs: Option<usize>,
        /// Session seconds per wall second: 1 = real time (default with an operator at the
        /// terminal, so think time is recorded), 0 = as fast as possible (default with
        /// --auto-accept; simulated devices only).
        #[arg(long, allow_negative_numbers = true, value_parser = non_negative)]
        speed: Option<f64>,
        /// Hardware config: the limits every trajectory must keep before it is sent to the
        /// bridge, and the drivers' timeouts (default: the built-in values of
        /// hardware/pa10-lab.ron).
        #[arg(long, conflicts_with = "sim")]
        hardware: Option<PathBuf>,
        /// Overwrite --out if it exists (without it, an existing file is refused).
        #[arg(long)]
        force: bool,
        /// Do not print a line per trial.
        #[arg(long)]
        quiet: bool,
    },
    /// The operator GUI: a live session against the simulated devices (the demo by default).
    Gui(LiveArgs),
    /// The operator app in the terminal (over SSH): the same views and keys as the GUI.
    Tui(LiveArgs),
    /// Replay a saved session: timeline, the same views as live.
    Replay {
        /// The session file to replay (`run --out`, a GUI or TUI session's save).
        file: PathBuf,
        /// In the GUI (the default).
        #[arg(long)]
        gui: bool,
        /// In the terminal UI.
        #[arg(long, conflicts_with = "gui")]
        tui: bool,
        /// Overlay the cost curve of a second session.
        #[arg(long)]
        compare: Option<PathBuf>,
    },
    /// Validate a session file and print a summary (and a stable digest of the learners).
    CheckSession {
        /// The session file to check (any format version; older ones are migrated in memory).
        file: PathBuf,
        /// Print the digest of the final learner state.
        #[arg(long)]
        digest: bool,
        /// Also write every trial as CSV.
        #[arg(long)]
        csv: Option<PathBuf>,
        /// Also draw the cost curve as PNG.
        #[arg(long)]
        png: Option<PathBuf>,
    },
    /// Simulators of the scale (MT-SICS on TCP and/or a pseudo-terminal) and the robot bridge
    /// (PROTOCOL.md on TCP), backed by the pouring model, with fault injection. Without
    /// address flags both start on 127.0.0.1 (scale 4001, bridge 4002). Runs until
    /// interrupted (or --for-s).
    #[command(after_help = SIM_FAULTS_HELP)]
    SimHardware {
        /// Serve the scale on this TCP address (127.0.0.1:0 picks a free port).
        #[arg(long)]
        scale_tcp: Option<String>,
        /// Serve the scale on a pseudo-terminal (its /dev/pts/N path is printed).
        #[arg(long)]
        scale_pty: bool,
        /// Serve the robot bridge on this TCP address.
        #[arg(long)]
        robot_tcp: Option<String>,
        /// Faults to inject, e.g. `false-zero=0.1,estop@2,robot.disconnect-upload@1` (see below).
        #[arg(long, default_value = "")]
        faults: String,
        /// Seed of every injected fault and noise draw.
        #[arg(long, default_value_t = 1, allow_negative_numbers = true, value_parser = seed)]
        seed: u64,
        /// Session configuration whose pouring set-up (glass, bottle, fill, start pose) is simulated.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Hardware config whose limits the simulated bridge enforces.
        #[arg(long)]
        hardware: Option<PathBuf>,
        /// Simulated time runs this many times faster than the wall clock (> 0; 1 = real time).
        /// Run the session with the same `--speed`.
        #[arg(long, default_value_t = 1.0, allow_negative_numbers = true, value_parser = positive)]
        time_scale: f64,
        /// Stop after this many seconds (default: run until interrupted).
        #[arg(long, allow_negative_numbers = true, value_parser = positive)]
        for_s: Option<f64>,
    },
    /// Check a trajectory (CSV t,y,z,phi, as `rollout` writes it) against the PA-10's
    /// joints: per-joint ranges, margins, peak speeds and manipulability; exits 1 with the
    /// reasons when the arm cannot execute it.
    CheckTrajectory {
        /// The trajectory: a CSV with a header `t,y,z,phi` on a uniform time grid.
        file: PathBuf,
        /// Hardware config whose limits and arm model to use (default: the shipped limits
        /// with the PA-10 model of hardware/pa10-lab-joints.ron).
        #[arg(long)]
        hardware: Option<PathBuf>,
    },
    /// Integrate a DMP set (RON) and write the trajectory as CSV.
    Rollout {
        /// DMP set written by `fit-demo`.
        file: PathBuf,
        /// Output CSV (t and one column per DOF).
        #[arg(long)]
        out: PathBuf,
    },
}

/// What `gui` and `tui` run.
#[derive(clap::Args)]
struct LiveArgs {
    /// Run the demo session (the default when neither --session nor --config is given).
    #[arg(long)]
    demo: bool,
    /// Continue a saved session live (a finished one is replayed).
    #[arg(long, conflicts_with_all = ["config", "demo"])]
    session: Option<PathBuf>,
    /// Start a new session from this configuration.
    #[arg(long, conflicts_with = "demo")]
    config: Option<PathBuf>,
    /// Where a new session is saved (default out/gui-session.ron; the demos: out/gui-demo-session.ron, out/tui-demo-session.ron).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run on the real scale at this URL (serial:///dev/ttyUSB0?baud=9600 or tcp://host:port)
    /// instead of the simulated devices; needs --robot.
    #[arg(long, requires = "robot", conflicts_with = "demo")]
    scale: Option<String>,
    /// Run on the robot bridge at this URL (tcp://host:port); needs --scale.
    #[arg(long, requires = "scale", conflicts_with = "demo")]
    robot: Option<String>,
    /// Hardware config for the real devices (limits, timeouts).
    #[arg(long, requires = "robot")]
    hardware: Option<PathBuf>,
}

impl LiveArgs {
    fn devices(&self) -> session_cmd::DeviceArgs {
        session_cmd::DeviceArgs {
            sim: false,
            scale: self.scale.clone(),
            robot: self.robot.clone(),
            hardware: self.hardware.clone(),
        }
    }
}

#[derive(Clone, Copy, ValueEnum)]
enum ExperimentName {
    /// Humanoids Fig. 2: sequencing, 2nd vs 3rd order.
    Fig2,
    /// RAS Fig. 4: combined and redundant learning curves, trajectories before/after.
    Fig4,
    /// RAS Fig. 5: test-cost histograms of 10 parameter rows after 3/6/9 epochs.
    Fig5,
    /// RAS Fig. 6: simulated robot, shape only.
    Fig6,
    /// RAS Fig. 7: simulated robot, combined, with annealing (C, D).
    Fig7,
    /// RAS Fig. 8: simulated robot, relearning after a bottle change; start from a demonstration.
    Fig8,
    /// Fig. 7's set-up with the sample-efficient learner (PI²-CMA) beside the paper's PI².
    #[value(name = "fig7-efficient")]
    Fig7Efficient,
    /// fig7-efficient with B's goal learned by the GP model instead of the VFA.
    #[value(name = "fig7-efficient-gp")]
    Fig7EfficientGp,
    /// Humanoids goal-only learning on the HOAP-3 plane (eq. 13).
    Hoap3,
    /// Every shape learner on the combined task, same seeds.
    Compare,
    /// RAS §3–4's findings as criteria under every combination of the open readings.
    Findings,
}

#[derive(Clone, Copy, ValueEnum)]
enum Method {
    /// Global least squares (normal equations by Cholesky; SVD when they are ill-conditioned).
    Ls,
    /// Recursive least squares (Humanoids eq. 11–12), sample by sample from `P₀ = 10⁸ I`.
    Rls,
    /// Locally weighted regression (Humanoids eq. 9): each kernel's weight on its own.
    Lwr,
}

/// Errors are for people: one message with its causes, never a backtrace (whatever
/// `RUST_BACKTRACE` says); exit 1, 2 for a wrong mode, 130 for an interrupted run. A panic
/// says it is a bug and what to report.
fn main() -> std::process::ExitCode {
    std::panic::set_hook(Box::new(|info| {
        let location = info.location().map(|l| format!(" at {}:{}", l.file(), l.line())).unwrap_or_default();
        let payload = pourlab_hardware::panic_text(info.payload());
        eprintln!(
            "pourlab {}: a thread failed ({payload}{location}). This is a bug: please report it with the \
             command you ran and this message. (A device thread that fails is reported to the session as a \
             fault and the session waits for you; a session's file holds every trial saved before.)",
            env!("CARGO_PKG_VERSION")
        );
    }));
    match real_main() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) if e.is::<session_cmd::Interrupted>() => {
            eprintln!("{e}");
            std::process::ExitCode::from(130)
        }
        Err(e) => {
            eprintln!("error: {e}");
            for cause in e.chain().skip(1) {
                eprintln!("  because: {cause}");
            }
            std::process::ExitCode::from(if e.is::<gui_cmd::WrongMode>() { 2 } else { 1 })
        }
    }
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    match &cli.command {
        Some(Command::Tui(_)) => gui_cmd::needs_terminal(
            "`pourlab tui`",
            "run it in a terminal (over SSH: `ssh -t`), or use `pourlab run …` for prompts on plain lines",
        )?,
        Some(Command::Gui(_)) => gui_cmd::needs_display(
            "`pourlab gui`",
            "use `pourlab tui …` in a terminal (the same session and keys), or `pourlab run …`",
        )?,
        _ => {}
    }
    match cli.command {
        None if gui::display_available() => gui_cmd::demo(Ui::Gui, None),
        None if std::io::stdout().is_terminal() && std::io::stdin().is_terminal() => gui_cmd::demo(Ui::Tui, None),
        None => session_cmd::demo(),
        Some(Command::Gui(a)) => gui_cmd::live(Ui::Gui, a.devices(), a.session, a.config, a.out),
        Some(Command::Tui(a)) => gui_cmd::live(Ui::Tui, a.devices(), a.session, a.config, a.out),
        Some(Command::Replay { file, gui: _, tui, compare }) => {
            gui_cmd::replay(if tui { Ui::Tui } else { Ui::Gui }, &file, compare.as_deref())
        }
        Some(Command::Run {
            config,
            resume,
            out,
            sim,
            scale,
            robot,
            hardware,
            auto_accept,
            epochs,
            speed,
            force,
            quiet,
        }) => session_cmd::run(session_cmd::RunOptions {
            config,
            resume,
            out,
            devices: session_cmd::DeviceArgs { sim, scale, robot, hardware },
            auto_accept,
            epochs,
            speed,
            force,
            verbose: !quiet,
        }),
        Some(Command::CheckSession { file, digest, csv, png }) => {
            session_cmd::check(&file, digest, csv.as_deref(), png.as_deref())
        }
        Some(Command::Experiment { name, runs, seed, out, threads }) => {
            if let Some(n) = threads {
                rayon::ThreadPoolBuilder::new()
                    .num_threads(n)
                    .build_global()
                    .context("setting up the worker threads")?;
            }
            run_experiment(name, runs, seed, out)
        }
        Some(Command::FitDemo { demo, order, kernels, method, tau, sigma_d, out, force }) => {
            let order = if order == "3" { Order::Third } else { Order::Second };
            let method = match method {
                Method::Ls => FitMethod::LeastSquares,
                Method::Rls => FitMethod::recursive(),
                Method::Lwr => FitMethod::LocallyWeighted,
            };
            let d = demo::read_demo(&demo)?;
            let report = demo::fit(&d, &demo::FitOptions { order, kernels, method, tau_s: tau, sigma_d })?;
            if let Some(note) = &report.resampled {
                println!("note: {note}");
            }
            for (name, rms) in &report.rms {
                println!("{name}: reproduction RMS error {rms:.6}");
            }
            match report.least_squares {
                Some((pourlab::lfd::LsSolver::Cholesky, cond)) => {
                    println!("least squares: normal equations by Cholesky (condition of AᵀA ≈ {cond:.1e})")
                }
                Some((pourlab::lfd::LsSolver::Svd, cond)) => println!(
                    "least squares: SVD of the basis (AᵀA is ill-conditioned, condition ≈ {cond:.1e}: some kernels have little support; fewer kernels or a larger --sigma-d fit better)"
                ),
                None => {}
            }
            if out.exists() && !force {
                bail!("{} exists; choose another --out, or pass --force to overwrite it", out.display());
            }
            demo::write_set(&out, &report.set)?;
            println!(
                "wrote {} ({} DOFs, {} kernels, {} samples)",
                out.display(),
                report.set.dofs.len(),
                kernels,
                d.t.len()
            );
            Ok(())
        }
        Some(Command::SimHardware {
            scale_tcp,
            scale_pty,
            robot_tcp,
            faults,
            seed,
            config,
            hardware,
            time_scale,
            for_s,
        }) => session_cmd::sim_hardware(session_cmd::SimHardwareOptions {
            scale_tcp,
            scale_pty,
            robot_tcp,
            faults,
            seed,
            config,
            hardware,
            time_scale,
            for_s,
        }),
        Some(Command::CheckTrajectory { file, hardware }) => {
            print!("{}", pourlab_ui::joints_cmd::check(&file, hardware.as_deref())?);
            Ok(())
        }
        Some(Command::Rollout { file, out }) => {
            let set = demo::read_set(&file)?;
            let n = demo::rollout(&set, &out)?;
            println!("wrote {} ({n} samples)", out.display());
            Ok(())
        }
    }
}

/// What `run --help` adds: the answers an operator types at the terminal.
const RUN_KEYS: &str = "\
Answers at the terminal (each prompt lists the ones it takes):
  Enter        bottle refilled and glass emptied: start the trial
  a / r / t    accept the reading / reject it (the trial becomes a gap) / read the scale again
  <grams>      enter the reading by hand (checked like a scale reading; flagged values ask to confirm)
  c            confirm a flagged typed value; after a failed save: continue unsaved
  y            after a fault: retry the trial (the arm first returns to the start pose); after a failed save: retry it
  k            skip the trial (the same key as in the TUI; x stops a trial, e is the e-stop)
  q            abort, at any time (also while the arm moves: q + Enter): motion stops, the attempt is
               recorded, the file is saved, `pourlab run --resume FILE` continues
Anything else is not taken as an answer: the prompt is asked again. At a terminal, the questions
that lead to motion (prepare, fault) take only lines typed after they are shown; piped input is
taken in order. While the arm moves, one line shows how far the motion is.
Ctrl-C (or SIGTERM) in a headless run (--auto-accept) is an abort too: exit 130.
The GUI (`pourlab gui`) and the TUI (`pourlab tui`, `?` for its keys) run the same sessions.";

/// What `sim-hardware --help` adds: the faults it can inject.
const SIM_FAULTS_HELP: &str = "\
--faults is a comma-separated list: `name=P` fires with probability P at each chance, `name@N` (or
`name@N+M`) at the N-th chance, `name` always, `name:X` sets a number. `scale.` or `robot.` in front
picks the device when both know a name.
Scale (a chance per S/SI/T/Z command): false-zero unstable silence late split garble cr-only lf-only
  unsolicited disconnect power-cycle kg drift error overload; settings noise-g (10) late-s (3) settle-s (0.5).
  Default: false-zero=0.05,noise-g:10 (RAS: one false zero in twenty, ±10 g).
Robot bridge, mid-trajectory (a chance per START): estop servo-alarm limit-switch deadman
  tracking-error watchdog (a heartbeat gap) disconnect; disconnect-upload (per upload); delay duplicate
  wrong-id (per reply); nan (per PROGRESS line); settings delay-s (0.3) progress-hz (10) watchdog-s (0.5)
  silence-s (2) heartbeat-s (0.1).";

/// `--runs`, `--epochs`, `--threads`, `--kernels`: a whole number, 1 or more.
fn count(s: &str) -> Result<usize, String> {
    let n: i64 = s.trim().parse().map_err(|_| format!("`{s}` is not a whole number"))?;
    usize::try_from(n).ok().filter(|n| *n >= 1).ok_or_else(|| format!("{n} is not allowed: give 1 or more"))
}

/// `--seed`: a whole number, 0 or more.
fn seed(s: &str) -> Result<u64, String> {
    s.trim().parse().map_err(|_| format!("`{s}` is not a seed: give a whole number, 0 or more"))
}

/// `--tau`, `--sigma-d`: a finite number > 0.
fn positive(s: &str) -> Result<f64, String> {
    let x: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x > 0.0 { Ok(x) } else { Err(format!("{x} is not allowed: it must be finite and > 0")) }
}

/// `--speed`: a finite number ≥ 0.
fn non_negative(s: &str) -> Result<f64, String> {
    let x: f64 = s.trim().parse().map_err(|_| format!("`{s}` is not a number"))?;
    if x.is_finite() && x >= 0.0 { Ok(x) } else { Err(format!("{x} is not allowed: it must be finite and ≥ 0")) }
}

fn run_experiment(name: ExperimentName, runs: Option<usize>, seed: u64, out: PathBuf) -> Result<()> {
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    match name {
        ExperimentName::Fig2 => {
            if runs.is_some() {
                bail!("fig2 is deterministic and has no runs; drop --runs");
            }
            let s = fig2::run(&out)?;
            for (order, jump) in s.jumps {
                println!("order {order}: largest acceleration jump at the join {jump:.4} 1/s²");
            }
            println!("wrote {}/fig2.csv and {}/fig2.png", out.display(), out.display());
        }
        ExperimentName::Fig4 => {
            print!("{}", learning::fig4(&out, runs.unwrap_or(1), seed)?);
            println!("wrote {0}/fig4.csv, {0}/fig4_traj.csv and {0}/fig4.png", out.display());
        }
        ExperimentName::Fig5 => {
            print!("{}", learning::fig5(&out, runs.unwrap_or(20), seed)?);
            println!("wrote {0}/fig5.csv and {0}/fig5.png", out.display());
        }
        ExperimentName::Fig6
        | ExperimentName::Fig7
        | ExperimentName::Fig8
        | ExperimentName::Fig7Efficient
        | ExperimentName::Fig7EfficientGp => {
            let n = match name {
                ExperimentName::Fig6 => "fig6",
                ExperimentName::Fig7 => "fig7",
                ExperimentName::Fig7Efficient => "fig7-efficient",
                ExperimentName::Fig7EfficientGp => "fig7-efficient-gp",
                _ => "fig8",
            };
            print!("{}", learning::robot_figure(&out, n, runs.unwrap_or(1), seed)?);
            println!("wrote {0}/{n}.csv and {0}/{n}.png", out.display());
        }
        ExperimentName::Hoap3 => {
            print!("{}", learning::hoap3(&out, runs.unwrap_or(20), seed)?);
            println!(
                "wrote {0}/hoap3.csv, {0}/hoap3_pa10.csv, {0}/hoap3_contour.csv, {0}/hoap3_pa10_contour.csv, \
                 {0}/hoap3_order.csv, {0}/hoap3.png and {0}/hoap3_field.png",
                out.display()
            );
        }
        ExperimentName::Compare => {
            print!("{}", learning::compare(&out, runs.unwrap_or(20), seed)?);
            println!("wrote {0}/compare.csv, {0}/compare_summary.csv and {0}/compare.png", out.display());
        }
        ExperimentName::Findings => {
            print!("{}", learning::findings(&out, runs.unwrap_or(20), seed)?);
            println!("wrote {0}/findings.csv and {0}/findings.md", out.display());
        }
    }
    Ok(())
}
