//! Where session files are saved. The runner saves after every trial and reports the
//! result to the session, which holds all motion after a failed save.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use pourlab::session::file::SessionFile;

/// A place to save session files.
pub trait Storage: Send {
    /// Saves `file`; the error says what failed, in words for the operator.
    fn save(&mut self, file: &SessionFile) -> Result<(), String>;
    /// Where the files go, for messages.
    fn describe(&self) -> String;
}

/// Writes `text` to `path` atomically: temporary file in the same directory, fsync,
/// rename over the target, fsync the directory. A crash leaves the old or the new file,
/// never a torn one. Errors name the file and the step that failed.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), String> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| format!("{} has no file name", path.display()))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    let step = |what: &str, p: &Path, e: std::io::Error| format!("{what} {}: {e}", p.display());
    {
        let mut f = std::fs::File::create(&tmp).map_err(|e| step("creating", &tmp, e))?;
        f.write_all(text.as_bytes()).map_err(|e| step("writing", &tmp, e))?;
        f.sync_all().map_err(|e| step("syncing", &tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| format!("renaming {} to {}: {e}", tmp.display(), path.display()))?;
    if let Ok(d) = std::fs::File::open(dir) {
        // directory fsync makes the rename durable; not every platform supports it
        let _ = d.sync_all();
    }
    Ok(())
}

/// Session files as RON on disk, written atomically.
#[derive(Debug, Clone)]
pub struct FileStorage {
    path: PathBuf,
}

impl FileStorage {
    /// Saves to `path`.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into() }
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Storage for FileStorage {
    fn save(&mut self, file: &SessionFile) -> Result<(), String> {
        let text = file.to_ron().map_err(|e| e.to_string())?;
        write_atomic(&self.path, &text)
    }

    fn describe(&self) -> String {
        self.path.display().to_string()
    }
}

/// Session files kept in memory (tests, demos without a file); can be told to fail.
#[derive(Debug, Clone, Default)]
pub struct MemoryStorage {
    /// Every saved file, in order.
    pub files: Arc<Mutex<Vec<SessionFile>>>,
    /// While set, saves fail with this message.
    pub fail_with: Arc<Mutex<Option<String>>>,
}

impl Storage for MemoryStorage {
    fn save(&mut self, file: &SessionFile) -> Result<(), String> {
        let fail = self.fail_with.lock().map_err(|_| "storage lock poisoned".to_string())?.clone();
        if let Some(msg) = fail {
            return Err(msg);
        }
        self.files.lock().map_err(|_| "storage lock poisoned".to_string())?.push(file.clone());
        Ok(())
    }

    fn describe(&self) -> String {
        "memory".into()
    }
}
