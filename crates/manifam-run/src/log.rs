//! The run log: `DIR/run.log` plus stderr. Lines from several threads (external workers' stderr,
//! progress) are written whole; on a terminal they are printed above the progress bars.

use indicatif::MultiProgress;
use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Instant;

struct Inner {
    file: Option<File>,
    bars: Option<MultiProgress>,
    stderr: bool,
}

/// A cloneable handle on the log.
#[derive(Clone)]
pub struct Log {
    inner: Arc<Mutex<Inner>>,
    start: Instant,
}

impl Log {
    /// Appends to `path` and echoes to stderr.
    pub fn open(path: &Path) -> std::io::Result<Log> {
        let file = OpenOptions::new().create(true).append(true).open(path)?;
        Ok(Log::new(Some(file), true))
    }

    /// Writes to stderr only.
    pub fn stderr() -> Log {
        Log::new(None, true)
    }

    /// Writes nowhere (library use and tests).
    pub fn silent() -> Log {
        Log::new(None, false)
    }

    fn new(file: Option<File>, stderr: bool) -> Log {
        Log {
            inner: Arc::new(Mutex::new(Inner {
                file,
                bars: None,
                stderr,
            })),
            start: Instant::now(),
        }
    }

    /// Prints stderr lines above these progress bars from now on.
    pub fn attach_bars(&self, bars: MultiProgress) {
        self.lock().bars = Some(bars);
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves nothing half-written that matters for a log.
        self.inner.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// Writes one line: with the elapsed time to the file, as is to stderr.
    pub fn line(&self, message: &str) {
        self.write(message, true);
    }

    /// Writes one line to the file only; to stderr when there is no file (nothing is lost).
    pub fn file_line(&self, message: &str) {
        self.write(message, false);
    }

    fn write(&self, message: &str, echo: bool) {
        let mut inner = self.lock();
        let elapsed = self.start.elapsed().as_secs_f64();
        if let Some(f) = inner.file.as_mut() {
            // A log that cannot be written must not stop the run.
            let _ = writeln!(f, "[{elapsed:9.3}s] {message}");
        }
        if inner.stderr && (echo || inner.file.is_none()) {
            match &inner.bars {
                Some(bars) => bars.suspend(|| eprintln!("{message}")),
                None => eprintln!("{message}"),
            }
        }
    }
}
