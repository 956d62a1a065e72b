//! `pourlab-ui` — the `pourlab` binary's pieces: the command line's subcommands, the
//! figures, and the operator GUI (eframe/egui/egui_plot). All numerics live in the
//! `pourlab` core crate and every session runs on `pourlab_hardware`'s runner: this crate
//! only reads and writes files, draws, and turns clicks and keys into operator events.

pub mod demo;
pub mod fig2;
pub mod files;
pub mod front;
pub mod gui;
pub mod gui_cmd;
pub mod joints_cmd;
pub mod learning;
pub mod plot;
pub mod session_cmd;
pub mod tui;

/// How a hint should invoke this program: `pourlab` when a `pourlab` is on `PATH` (or
/// when the running binary is not `pourlab` at all: a test, a library user), else the
/// path of the running binary, relative to the working directory when it lies below it —
/// `target/debug/pourlab` right after the README's `cargo run`, before any install.
pub fn invocation() -> &'static str {
    static NAME: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    NAME.get_or_init(|| {
        let exe = match std::env::current_exe() {
            Ok(e) if e.file_stem().is_some_and(|s| s == "pourlab") => e,
            _ => return "pourlab".into(),
        };
        let on_path = std::env::var_os("PATH")
            .is_some_and(|p| std::env::split_paths(&p).any(|d| d.join(exe.file_name().unwrap_or_default()).is_file()));
        if on_path {
            return "pourlab".into();
        }
        let shown = std::env::current_dir().ok().and_then(|cwd| exe.strip_prefix(cwd).ok().map(|p| p.to_path_buf()));
        shown.unwrap_or(exe).display().to_string()
    })
}

/// A command line to suggest: [`invocation`] followed by `args`.
pub fn command(args: &str) -> String {
    format!("{} {args}", invocation())
}
