//! Invariant: the core crate depends on no UI, terminal, serial or network crate.

// a test of the core, not the core: it may read files, print and time (clippy.toml)
#![allow(clippy::disallowed_methods, clippy::disallowed_types, clippy::disallowed_macros)]

use std::process::Command;

const FORBIDDEN: &[&str] = &[
    "egui",
    "eframe",
    "egui_plot",
    "ratatui",
    "crossterm",
    "serialport",
    "winit",
    "tokio",
    "mio",
    "plotters",
    "indicatif",
    "rayon",
    "pourlab-ui",
    "pourlab-hardware",
];

#[test]
fn core_dependency_tree_has_no_ui_or_device_crates() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "-p", "pourlab", "-e", "normal", "--prefix", "none", "--format", "{p}"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let tree = String::from_utf8_lossy(&out.stdout);
    assert!(tree.lines().count() > 3, "suspiciously small tree:\n{tree}");
    for line in tree.lines() {
        let name = line.split_whitespace().next().unwrap_or("");
        assert!(!FORBIDDEN.contains(&name), "core depends on `{name}`:\n{tree}");
    }
}
