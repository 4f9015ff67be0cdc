//! The run directory: what may be in it before a run, and how a run is cleared from it.

use crate::error::bad_input;
use crate::output;
use crate::store::Store;
use anyhow::{Context, Result};
use std::path::Path;

/// Removes a previous run's store and outputs from `dir` (for `--force`, and for the embedding
/// programs of [`crate::run`]).
pub fn clear_run(dir: &Path) -> Result<()> {
    for name in [
        crate::store::STORE_FILE,
        "run.sqlite-wal",
        "run.sqlite-shm",
        output::MODEL_FILE,
        output::SUMMARY_FILE,
        output::SAMPLES_FILE,
        output::LOG_FILE,
    ] {
        let p = dir.join(name);
        if p.exists() {
            std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        }
    }
    let c = dir.join(output::CANDIDATES_DIR);
    if c.exists() {
        std::fs::remove_dir_all(&c).with_context(|| format!("removing {}", c.display()))?;
    }
    Ok(())
}

/// The files a run directory may hold before its store exists (a run that stopped before it
/// started); any other entry means the directory is not a run's.
const PRE_STORE_FILES: [&str; 2] = [crate::lock::LOCK_FILE, output::LOG_FILE];

/// Refuses, before anything is written, an `--out` that is a file or a non-empty directory that
/// holds no run (unless `force`): a run would overwrite files that are not its own.
pub fn check_out_dir(dir: &Path, force: bool) -> Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(bad_input(format!(
            "--out {} is a file, not a directory: choose a directory (it is created if missing)",
            dir.display()
        )));
    }
    if !dir.is_dir() || Store::path_in(dir).exists() || force {
        return Ok(());
    }
    let entries = std::fs::read_dir(dir)
        .with_context(|| format!("reading output directory {}", dir.display()))?;
    for entry in entries {
        let name = entry?.file_name();
        if !PRE_STORE_FILES.iter().any(|f| name == *f) {
            return Err(bad_input(format!(
                "--out {} holds files but no run ({} among them): choose an empty or new directory, or pass --force to write the run's files ({}, {}, ...) beside them",
                dir.display(),
                name.to_string_lossy(),
                output::SAMPLES_FILE,
                output::SUMMARY_FILE
            )));
        }
    }
    Ok(())
}

/// Marks an error raised before the pipeline evaluated anything (the evaluator did not start).
#[derive(Debug)]
pub struct NotStarted;

impl std::fmt::Display for NotStarted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("the evaluator did not start")
    }
}

impl std::error::Error for NotStarted {}
