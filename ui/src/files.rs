//! What kind of file a path holds, so every command can refuse a file of the wrong kind
//! with what it is and what to run instead (a session file given to `run --config`, a
//! config given to `check-session`, …).
//!
//! RON files are told apart by their top-level fields (read with `ron::Value`, so comments
//! and layout do not matter): a session file has `format_version`, a DMP set `params` and
//! `dofs`, a hardware config `limits` with `scale` or `robot` settings, a session config
//! any of its own fields. CSV files by their header: a demonstration starts with `t`, a
//! trials export with `trial`.

use std::fmt;
use std::path::Path;

use anyhow::{Context, Result, bail};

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
