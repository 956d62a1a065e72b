//! Where session files are saved. The runner saves after every trial and reports the
//! result to the session, which holds all motion after a failed save.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use pourlab::session::file::SessionFile;

/// Why a session file was not saved.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum StorageError {
    /// The session could not be written as RON.
    #[error("the session could not be written as RON: {0}")]
    Encode(String),
    /// A step of the atomic write failed.
    #[error("{step} {path}: {error}")]
    Io {
        /// `creating`, `writing`, `syncing` or `renaming … to`.
        step: &'static str,
        /// The file the step was on (for a rename: the target).
        path: PathBuf,
        /// The system's kind of error (a full disk, a missing directory, no permission).
        kind: std::io::ErrorKind,
        /// The I/O error's message, as its `Display` gives it.
        error: String,
    },
    /// The path names no file.
    #[error("{} has no file name", path.display())]
    NoFileName {
        /// The path as passed, which has no final component (empty, a root, or ending in `..`).
        path: PathBuf,
    },
    /// The storage refuses (a test double told to fail, a poisoned lock).
    #[error("{0}")]
    Refused(String),
}

/// A place to save session files.
pub trait Storage: Send {
    /// Saves `file`; the error says what failed.
    fn save(&mut self, file: &SessionFile) -> Result<(), StorageError>;
    /// Where the files go, for messages.
    fn describe(&self) -> String;
}

/// Writes `text` to `path` atomically: temporary file in the same directory, fsync,
/// rename over the target, fsync the directory. A crash leaves the old or the new file,
/// never a torn one. Errors name the file and the step that failed.
pub fn write_atomic(path: &Path, text: &str) -> Result<(), StorageError> {
    let dir = path.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
    let name = path.file_name().ok_or_else(|| StorageError::NoFileName { path: path.to_path_buf() })?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    let step = |step: &'static str, p: &Path, e: std::io::Error| StorageError::Io {
        step,
        path: p.to_path_buf(),
        kind: e.kind(),
        error: e.to_string(),
    };
    {
        let mut f = std::fs::File::create(&tmp).map_err(|e| step("creating", &tmp, e))?;
        f.write_all(text.as_bytes()).map_err(|e| step("writing", &tmp, e))?;
        f.sync_all().map_err(|e| step("syncing", &tmp, e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| step("renaming the temporary file to", path, e))?;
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
    /// A storage writing to `path` at each save; nothing is opened or created before then.
    pub fn new(path: impl Into<PathBuf>) -> Self {
        Self { path: path.into() }
    }

    /// The file every save replaces atomically, as given to [`FileStorage::new`].
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Storage for FileStorage {
    fn save(&mut self, file: &SessionFile) -> Result<(), StorageError> {
        let text = file.to_ron().map_err(|e| StorageError::Encode(e.to_string()))?;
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
    fn save(&mut self, file: &SessionFile) -> Result<(), StorageError> {
        let poisoned = || StorageError::Refused("storage lock poisoned".into());
        let fail = self.fail_with.lock().map_err(|_| poisoned())?.clone();
        if let Some(msg) = fail {
            return Err(StorageError::Refused(msg));
        }
        self.files.lock().map_err(|_| poisoned())?.push(file.clone());
        Ok(())
    }

    fn describe(&self) -> String {
        "memory".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_failed_write_is_typed_with_its_step_path_and_kind() {
        let e = write_atomic(Path::new("/nonexistent-dir-pourlab/s.ron"), "x").unwrap_err();
        match &e {
            StorageError::Io { step, path, kind, .. } => {
                assert_eq!(*step, "creating");
                assert!(path.ends_with(".s.ron.tmp"), "{}", path.display());
                assert_eq!(*kind, std::io::ErrorKind::NotFound);
            }
            other => panic!("{other:?}"),
        }
        assert!(e.to_string().starts_with("creating /nonexistent-dir-pourlab/.s.ron.tmp: "), "{e}");
    }
}
