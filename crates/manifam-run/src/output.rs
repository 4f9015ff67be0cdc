//! The files of a run directory, written atomically (temporary file, then rename):
//! `model.json`, `candidates/m{m}_k{k}.json`, `summary.json`, `samples.csv`.

use crate::config::RunConfig;
use crate::error::bad_input;
use crate::store::{EvaluatorErrors, Store};
use crate::summary::{BestSummary, CandidateSummary, Discarded, StageSummary, Summary};
use crate::timing::StageTimes;
use anyhow::Result;
use manifam::family::Family;
use manifam::pipeline::{Candidate, RunResult};
use std::path::{Path, PathBuf};

/// The winning family.
pub const MODEL_FILE: &str = "model.json";
/// The run's summary.
pub const SUMMARY_FILE: &str = "summary.json";
/// Every evaluation of the run.
pub const SAMPLES_FILE: &str = "samples.csv";
/// Directory of the candidate models.
pub const CANDIDATES_DIR: &str = "candidates";
/// The run log.
pub const LOG_FILE: &str = "run.log";

pub use manifam::io::write_atomic;

/// Path of candidate (m, k) inside run directory `dir`.
pub fn candidate_path(dir: &Path, m: usize, k: usize) -> PathBuf {
    dir.join(CANDIDATES_DIR).join(format!("m{m}_k{k}.json"))
}

/// The candidate's family file; a discarded one carries `"discarded": reason` as its first field.
pub fn candidate_json(c: &Candidate) -> String {
    let json = c.family.to_json();
    match (&c.discarded, json.strip_prefix('{')) {
        (Some(reason), Some(rest)) => {
            let reason = serde_json::to_string(reason).expect("a string serialises");
            let sep = if rest.trim_start().starts_with('}') {
                ""
            } else {
                ","
            };
            format!("{{\n  \"discarded\": {reason}{sep}{rest}")
        }
        _ => json,
    }
}

/// The model's family file with `"target_met"` as its first field: `false` when no candidate
/// reached the success target and the file holds the one that came closest.
pub fn model_json(c: &Candidate, target_met: bool) -> String {
    let json = c.family.to_json();
    match json.strip_prefix('{') {
        Some(rest) => format!("{{\n  \"target_met\": {target_met},{rest}"),
        None => json,
    }
}

/// What the summary needs besides the pipeline's result.
pub struct RunInfo<'a> {
    /// The resolved configuration.
    pub config: &'a RunConfig,
    /// The run seed.
    pub seed: u64,
    /// Wall time of the pipeline in this process.
    pub seconds: f64,
    /// Threads of the pool it ran on.
    pub threads: usize,
    /// Evaluator and store time per stage in this process.
    pub times: &'a StageTimes,
    /// θ of the run that ended as `evaluator_error`, and why.
    pub evaluator_errors: &'a EvaluatorErrors,
}

/// `summary.json`'s text.
pub fn summary_json(result: &RunResult, info: &RunInfo<'_>) -> String {
    let best = result.model_candidate().map(|c| BestSummary {
        m: c.m,
        k: c.k,
        r: c.r,
        squared_distance: c.squared_distance,
        success_rate: Some(c.success_rate),
        success_interval: Some(c.success_interval),
    });
    let summary = Summary {
        task: info.config.task.clone(),
        seed: info.seed,
        best,
        target_met: result.target_met(),
        candidates: result
            .candidates
            .iter()
            .map(|c| CandidateSummary {
                m: c.m,
                k: c.k,
                r: Some(c.r),
                squared_distance: c.squared_distance,
                success_rate: Some(c.success_rate),
                success_interval: Some(c.success_interval),
                discarded: match &c.discarded {
                    None => Discarded::Kept,
                    Some(reason) => Discarded::Reason(reason.clone()),
                },
                evaluations: c.evaluations,
            })
            .collect(),
        evaluations: result.evaluations,
        successes: result.successes,
        seconds: info.seconds,
        test_set_size: result.test_set_size,
        stages: result
            .stages
            .iter()
            .map(|s| {
                let i = s.stage as usize;
                StageSummary {
                    stage: s.stage.as_str().to_string(),
                    evaluations: s.evaluations,
                    successes: s.successes,
                    seconds: s.seconds,
                    evaluator_seconds: Some(info.times.evaluator.get(i).copied().unwrap_or(0.0)),
                    store_seconds: Some(info.times.store.get(i).copied().unwrap_or(0.0)),
                }
            })
            .collect(),
        volume: result.volume,
        evaluator_errors: Some(info.evaluator_errors.clone()),
        config: info.config,
        slice_dims: Some([info.config.slice_dims.0, info.config.slice_dims.1]),
        manifam_version: Some(env!("CARGO_PKG_VERSION").to_string()),
        threads: Some(info.threads as u64),
    };
    let mut s = serde_json::to_string_pretty(&summary).expect("summary serialises");
    s.push('\n');
    s
}

/// Writes every output of a finished run into `dir`.
pub fn write_outputs(
    dir: &Path,
    result: &RunResult,
    info: &RunInfo<'_>,
    store: &Store,
) -> Result<()> {
    std::fs::create_dir_all(dir.join(CANDIDATES_DIR))?;
    for c in &result.candidates {
        write_atomic(&candidate_path(dir, c.m, c.k), candidate_json(c).as_bytes())?;
    }
    if let Some(c) = result.model_candidate() {
        write_atomic(
            &dir.join(MODEL_FILE),
            model_json(c, result.target_met()).as_bytes(),
        )?;
    }
    let mut csv = Vec::new();
    store.write_samples_csv(info.config.space.names(), &mut csv)?;
    write_atomic(&dir.join(SAMPLES_FILE), &csv)?;
    write_atomic(
        &dir.join(SUMMARY_FILE),
        summary_json(result, info).as_bytes(),
    )?;
    Ok(())
}

/// Reads a model file: `model.json` or a candidate, whose `"discarded"` marker (added by
/// [`candidate_json`]) is set aside with a note on stderr. Every failure is bad input.
pub fn load_model(path: &Path) -> Result<Family> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad_input(format!("model file {}: {e}", path.display())))?;
    let mut value: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| bad_input(format!("model file {}: not JSON: {e}", path.display())))?;
    let discarded = value.as_object_mut().and_then(|o| o.remove("discarded"));
    let family = match discarded {
        None => Family::from_json(&text),
        Some(reason) => {
            eprintln!(
                "note: {} is a discarded candidate ({reason})",
                path.display()
            );
            Family::from_json(&value.to_string())
        }
    };
    family.map_err(|e| bad_input(format!("{}: {e}", path.display())))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atomic_write_replaces_whole_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a.json");
        write_atomic(&p, b"first").unwrap();
        write_atomic(&p, b"second").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"second");
        assert_eq!(
            std::fs::read_dir(dir.path()).unwrap().count(),
            1,
            "no temporary file left"
        );
    }

    #[test]
    fn a_failed_atomic_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        // The rename cannot replace a non-empty directory: the write fails after the data went out.
        let p = dir.path().join("samples.csv");
        std::fs::create_dir(&p).unwrap();
        std::fs::write(p.join("inside"), b"x").unwrap();
        assert!(write_atomic(&p, b"rows").is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["samples.csv"], "only the directory remains");
    }
}
