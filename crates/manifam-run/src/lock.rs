//! One process per run directory. `run` and `resume` hold an exclusive advisory lock on
//! `DIR/run.lock` for as long as they work in DIR, so a second process started on the same directory
//! stops at once instead of interleaving its evaluations with the first one's. The operating system
//! drops the lock when the holder exits, however it exits, so a killed run never leaves a stale lock
//! behind and `resume` can always take over.

use crate::error::bad_input;
use anyhow::{Context, Result};
use std::fs::{File, OpenOptions, TryLockError};
use std::path::Path;

/// The lock file inside a run directory. It stays empty: only the lock on it matters.
pub const LOCK_FILE: &str = "run.lock";

/// An exclusive hold on a run directory, released when dropped.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
}

impl RunLock {
    /// Takes the lock of run directory `dir` (which must exist), or fails with a bad-input error
    /// naming the directory when another process holds it.
    pub fn acquire(dir: &Path) -> Result<RunLock> {
        let path = dir.join(LOCK_FILE);
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .with_context(|| format!("opening the lock file {}", path.display()))?;
        match file.try_lock() {
            Ok(()) => Ok(RunLock { _file: file }),
            Err(TryLockError::WouldBlock) => Err(bad_input(format!(
                "another manifam process is working in {}: wait for it to finish (or stop it), or choose another --out",
                dir.display()
            ))),
            Err(TryLockError::Error(e)) => Err(e).with_context(|| format!("locking {}", path.display())),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_until_the_first_lets_go() {
        let tmp = tempfile::tempdir().unwrap();
        let first = RunLock::acquire(tmp.path()).unwrap();
        let err = RunLock::acquire(tmp.path()).unwrap_err();
        assert_eq!(crate::error::exit_code(&err), crate::error::EXIT_BAD_INPUT);
        assert!(err.to_string().contains("another manifam process"), "{err}");
        drop(first);
        RunLock::acquire(tmp.path()).unwrap();
    }
}
