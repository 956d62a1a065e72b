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
pub mod learning;
pub mod plot;
pub mod session_cmd;
pub mod tui;
