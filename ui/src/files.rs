//! What kind of file a path holds, so every command can refuse a file of the wrong kind
//! with what it is and what to run instead (a session file given to `run --config`, a
//! config given to `check-session`, …).
//!
//! RON files are told apart by their top-level fields (read with `ron::Value`, so comments
//! and layout do not matter): a session file has `format_version`, a DMP set `params` and
//! `dofs`, a hardware config `limits` with `scale` or `robot` settings, a session config
//! any of its own fields. CSV files by their header: a demonstration starts with `t`, a
//! trials export with `trial`.
//!
//! Also the readers of the files every front end opens (a session, a session
//! configuration, a hardware configuration), and the exports of a session (trials CSV,
//! cost-curve PNG), so that the CLI, the GUI and the TUI read and write them one way.

use std::fmt;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use pourlab::session::config::SessionConfig;
use pourlab::session::file::SessionFile;
use pourlab_hardware::config::HardwareConfig;

/// The kinds of files pourlab reads and writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A saved session (`pourlab run --out`).
    Session,
    /// A session configuration (`sessions/sim-robot.ron`).
    SessionConfig,
    /// A hardware configuration (limits and device settings of the real set-up).
    HardwareConfig,
    /// A DMP set (`pourlab fit-demo --out`).
    DmpSet,
    /// A demonstration CSV (`t,y,z,phi`).
    Demonstration,
    /// A CSV of trials (`check-session --csv`).
    TrialsCsv,
}

impl FileKind {
    fn article(self) -> &'static str {
        match self {
            Self::Session => "a session file",
            Self::SessionConfig => "a session configuration",
            Self::HardwareConfig => "a hardware configuration",
            Self::DmpSet => "a DMP set",
            Self::Demonstration => "a demonstration CSV",
            Self::TrialsCsv => "a CSV of trials (written by check-session --csv)",
        }
    }

    /// What to run with a file of this kind.
    fn what_to_run(self, path: &str) -> String {
        match self {
            Self::Session => {
                format!(
                    "`{p} check-session {path}`, `{p} replay {path}` or `{p} run --resume {path} --sim`",
                    p = crate::invocation()
                )
            }
            Self::SessionConfig => format!("`{} run --config {path} --out SESSION.ron --sim`", crate::invocation()),
            Self::HardwareConfig => {
                format!(
                    "`{} run --config SESSION-CONFIG.ron --hardware {path} --scale URL --robot URL --out S.ron`",
                    crate::invocation()
                )
            }
            Self::DmpSet => format!("`{} rollout {path} --out TRAJ.csv`", crate::invocation()),
            Self::Demonstration => {
                format!("`{} fit-demo {path} --order 3 --kernels 15 --out DMP.ron`", crate::invocation())
            }
            Self::TrialsCsv => "nothing: it is an export, for plotting elsewhere".into(),
        }
    }
}

impl fmt::Display for FileKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.article())
    }
}

const SESSION_CONFIG_FIELDS: &[&str] =
    &["name", "seed", "schedule", "policy", "sim", "fill_g", "tilt", "timeouts", "validation", "safety"];

/// The kind of the file `text` (read from `path`), if it is recognisably one of pourlab's.
pub fn sniff(path: &Path, text: &str) -> Option<FileKind> {
    let is_csv = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv"));
    if is_csv || !text.trim_start().starts_with(['(', '/']) {
        let header = text.lines().next().unwrap_or("");
        let first = header.split(',').next().unwrap_or("").trim();
        return match first {
            "t" => Some(FileKind::Demonstration),
            "trial" => Some(FileKind::TrialsCsv),
            _ => None,
        };
    }
    let Ok(ron::Value::Map(map)) = ron::from_str::<ron::Value>(text) else {
        return None;
    };
    let keys: Vec<String> = map
        .iter()
        .filter_map(|(k, _)| match k {
            ron::Value::String(s) => Some(s.clone()),
            _ => None,
        })
        .collect();
    let has = |k: &str| keys.iter().any(|x| x == k);
    if has("format_version") || (has("trials") && has("config")) {
        Some(FileKind::Session)
    } else if has("dofs") || (has("params") && !has("schedule")) {
        Some(FileKind::DmpSet)
    } else if has("limits") && (has("scale") || has("robot")) && !has("schedule") {
        Some(FileKind::HardwareConfig)
    } else if keys.iter().any(|k| SESSION_CONFIG_FIELDS.contains(&k.as_str())) {
        Some(FileKind::SessionConfig)
    } else {
        None
    }
}

/// Reads `path` as text, checking that it holds a file of kind `want` (a file of no
/// recognisable kind is passed on, for the parser to report exactly what is wrong).
/// `what` names the option or argument it was given to (`--config`).
pub fn read_expecting(path: &Path, want: FileKind, what: &str) -> Result<String> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    check_kind(path, &text, want, what)?;
    Ok(text)
}

/// Refuses `text` (from `path`) when it is recognisably another kind than `want`.
pub fn check_kind(path: &Path, text: &str, want: FileKind, what: &str) -> Result<()> {
    match sniff(path, text) {
        Some(kind) if kind != want => {
            let p = path.display().to_string();
            bail!("{p} is {kind}, but {what} takes {want}; for this file run {}", kind.what_to_run(&p))
        }
        _ => Ok(()),
    }
}

/// Reads a session file; errors name the file, line and column.
pub fn read_session(path: &Path) -> Result<SessionFile> {
    let text = read_expecting(path, FileKind::Session, "this command")?;
    SessionFile::from_ron(&text).map_err(|e| anyhow!("{}: {e}", path.display()))
}

/// Reads a session configuration (RON); errors name the file, line and column.
pub fn read_config(path: &Path) -> Result<SessionConfig> {
    let text = read_expecting(path, FileKind::SessionConfig, "--config")?;
    let cfg: SessionConfig = ron::from_str(&text).map_err(|e| {
        let (line, col, msg) = pourlab::error::ron_error(&e, &text);
        anyhow!("{}:{line}:{col}: {msg}", path.display())
    })?;
    cfg.validate().map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(cfg)
}

/// Reads a hardware config (limits and device settings); errors name the file, line and
/// column, and a file of another kind is refused.
pub fn read_hardware(path: &Path) -> Result<HardwareConfig> {
    let text = read_expecting(path, FileKind::HardwareConfig, "--hardware")?;
    Ok(HardwareConfig::from_ron(&text, &path.display().to_string())?)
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
    for t in &f.record.trials {
        w.write_record([
            (t.index + 1).to_string(),
            (t.epoch + 1).to_string(),
            t.stage.map(|s| s.kind()).unwrap_or("").to_string(),
            t.status.word().to_string(),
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
    use crate::plot::{COLORS, Mark, Panel, Series, panels_png};
    let timeline = pourlab::session::replay::Timeline::new(f.clone()).map_err(|e| anyhow!("{e}"))?;
    let frame = timeline.view(usize::MAX).map_err(|e| anyhow!("{e}"))?;
    let all: Vec<(f64, f64)> =
        frame.costs.iter().map(|c| ((c.trial + 1) as f64, c.cost_g.unwrap_or(f64::NAN))).collect();
    let tests: Vec<(f64, f64)> =
        frame.costs.iter().filter(|c| c.test).map(|c| ((c.trial + 1) as f64, c.cost_g.unwrap_or(f64::NAN))).collect();
    let panel = Panel {
        title: "Spilled per trial".into(),
        x_label: "trial".into(),
        y_label: "spilled [g] (eq. 14)".into(),
        series: vec![
            Series {
                label: "all trials (gaps: rejected readings)".into(),
                points: &all,
                color: COLORS[0],
                mark: Mark::Line,
            },
            Series { label: "noise-free test".into(), points: &tests, color: COLORS[1], mark: Mark::Dots },
        ],
    };
    // the session's name can be a sentence: at most 90 characters of it in the caption
    let name: String = f.config.name.chars().take(90).collect();
    let more = if f.config.name.chars().count() > 90 { "…" } else { "" };
    let caption = format!(
        "session \"{name}{more}\" (seed {}): {} trials, {} accepted   ·   pourlab {}",
        f.config.seed,
        frame.costs.len(),
        frame.costs.iter().filter(|c| c.cost_g.is_some()).count(),
        env!("CARGO_PKG_VERSION")
    );
    panels_png(out, &[panel], 1, (1100, 450), &caption)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shipped_files_are_recognised() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        for (file, kind) in [
            ("sessions/example-session.ron", FileKind::Session),
            ("sessions/sim-robot.ron", FileKind::SessionConfig),
            ("sessions/demo-human.csv", FileKind::Demonstration),
        ] {
            let p = root.join(file);
            let text = std::fs::read_to_string(&p).unwrap();
            assert_eq!(sniff(&p, &text), Some(kind), "{file}");
        }
        let set = "(params: (k: 1.0), dofs: [])";
        assert_eq!(sniff(Path::new("x.ron"), set), Some(FileKind::DmpSet));
        assert_eq!(sniff(Path::new("x.ron"), "(seed: 3)"), Some(FileKind::SessionConfig));
        assert_eq!(sniff(Path::new("x.ron"), "(foo: 3)"), None);
        assert_eq!(sniff(Path::new("x.ron"), "not ron at all"), None);
    }

    #[test]
    fn the_wrong_kind_says_what_it_is_and_what_to_run() {
        let e = check_kind(Path::new("s.ron"), "(format_version: 3)", FileKind::SessionConfig, "--config")
            .unwrap_err()
            .to_string();
        assert!(e.contains("s.ron is a session file, but --config takes a session configuration"), "{e}");
        assert!(e.contains("pourlab run --resume s.ron"), "{e}");
        assert!(check_kind(Path::new("c.ron"), "(seed: 1)", FileKind::SessionConfig, "--config").is_ok());
    }
}
